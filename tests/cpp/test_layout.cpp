// The layout cost against central differences, and the minimiser against known optima.
#include "sgbot/layout.hpp"

#include <gtest/gtest.h>

#include <random>
#include <stdexcept>

namespace {

using sgbot::layout::Centres;
using sgbot::layout::Terms;
using sgbot::layout::Weights;

// Every term kind on 5 nodes, with violations at the random points used below.
Terms all_terms() {
  Terms t;
  t.num_nodes = 5;
  t.order_a = {0, 1};
  t.order_b = {1, 2};
  t.order_axis = {0, 1};
  t.order_sign = {1.0, -1.0};
  t.order_clear = {0.05, 0.04};
  t.order_space = {0.12, 0.1};
  t.align_a = {0};
  t.align_b = {1};
  t.align_axis = {1};
  t.align_offset = {0.01};
  t.close_a = {3};
  t.close_b = {2};
  t.close_limit = {0.05};
  t.close_dz = {0.02};
  t.sym_a = {4};
  t.sym_b = {0};
  t.support_a = {4};
  t.support_b = {3};
  t.support_limit_x = {0.02};
  t.support_limit_y = {0.03};
  t.pair_a = {0, 1, 2};
  t.pair_b = {1, 2, 3};
  t.pair_gap_x = {0.3, 0.3, 0.3};
  t.pair_gap_y = {0.3, 0.3, 0.3};
  t.pull_nodes = {1, 2, 3};
  t.centre_x = 0.1;
  t.centre_y = -0.05;
  return t;
}

Centres random_centres(std::int64_t n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  Centres P(n, 2);
  for (std::int64_t i = 0; i < n; ++i) P.row(i) << u(rng), u(rng);
  return P;
}

TEST(LayoutCost, GradientMatchesCentralDifferences) {
  const Terms t = all_terms();
  const Weights w;
  const std::vector<std::int64_t> variable = {0, 1, 2, 3, 4};
  for (std::uint32_t seed = 0; seed < 20; ++seed) {
    const Centres P = random_centres(5, seed), home = random_centres(5, seed + 100);
    Centres G;
    const double f = sgbot::layout::cost(t, w, 0.7, 0.05, P, &home, variable, &G);
    EXPECT_GT(f, 0.0);
    const double h = 1e-7;
    for (int i = 0; i < 5; ++i)
      for (int k = 0; k < 2; ++k) {
        Centres Pp = P, Pm = P;
        Pp(i, k) += h;
        Pm(i, k) -= h;
        const double num = (sgbot::layout::cost(t, w, 0.7, 0.05, Pp, &home, variable, nullptr) -
                            sgbot::layout::cost(t, w, 0.7, 0.05, Pm, &home, variable, nullptr)) /
                           (2 * h);
        // the terms are piecewise smooth: a kink within h of P is unlikely at these seeds
        EXPECT_NEAR(G(i, k), num, 1e-4 * std::max(1.0, std::abs(num))) << "seed " << seed << " node " << i;
      }
  }
}

TEST(LayoutCost, SingleTermsByHand) {
  Terms t;
  t.num_nodes = 2;
  t.order_a = {0};
  t.order_b = {1};
  t.order_axis = {0};
  t.order_sign = {1.0};  // left of: P[0].x + clear <= P[1].x
  t.order_clear = {0.1};
  t.order_space = {0.0};
  Centres P(2, 2);
  P << 0.0, 0.0, 0.05, 0.0;  // violation 0.05
  Centres G;
  const Weights w;
  EXPECT_NEAR(sgbot::layout::cost(t, w, 0.0, 0.0, P, nullptr, {}, &G), 1000.0 * 0.05 * 0.05, 1e-12);
  EXPECT_NEAR(G(0, 0), 2 * 1000.0 * 0.05, 1e-9);
  EXPECT_NEAR(G(1, 0), -2 * 1000.0 * 0.05, 1e-9);
  P(1, 0) = 0.2;  // satisfied
  EXPECT_EQ(sgbot::layout::cost(t, w, 0.0, 0.0, P, nullptr, {}, &G), 0.0);
}

TEST(LayoutMinimize, SeparatesOverlapAndKeepsFixedRow) {
  // Two 0.1 m boxes (gap sums 0.2) overlapping by 0.1 along x; node 0 fixed, node 1 free with a
  // spring home at its start: the optimum pushes node 1 to x = 0.2 (plus the spring's give).
  Terms t;
  t.num_nodes = 2;
  t.pair_a = {0};
  t.pair_b = {1};
  t.pair_gap_x = {0.2};
  t.pair_gap_y = {0.2};
  Centres P0(2, 2), lo(2, 2), hi(2, 2);
  P0 << 0.0, 0.0, 0.1, 0.0;
  lo.setConstant(-1.0);
  hi.setConstant(1.0);
  const Weights w;
  const auto r = sgbot::layout::minimize(t, w, 0.0, 0.0, P0, &P0, {1}, lo, hi, {});
  EXPECT_EQ(r.P(0, 0), 0.0);
  EXPECT_EQ(r.P(0, 1), 0.0);
  // stationary point of 1000 (0.2 - x)^2 + (x - 0.1)^2: x = (200 + 0.1) / 1001
  EXPECT_NEAR(r.P(1, 0), (200.0 + 0.1) / 1001.0, 1e-6);
  EXPECT_NEAR(r.P(1, 1), 0.0, 1e-9);
  EXPECT_GT(r.evaluations, 1);
}

TEST(LayoutMinimize, RespectsBounds) {
  Terms t = all_terms();
  const Weights w;
  Centres P0 = random_centres(5, 7), lo(5, 2), hi(5, 2);
  lo.setConstant(-0.1);
  hi.setConstant(0.1);
  const auto r = sgbot::layout::minimize(t, w, 1.0, 0.05, P0, nullptr, {1, 2, 3, 4}, lo, hi, {});
  for (int i = 1; i < 5; ++i)
    for (int k = 0; k < 2; ++k) {
      EXPECT_GE(r.P(i, k), -0.1);
      EXPECT_LE(r.P(i, k), 0.1);
    }
  EXPECT_EQ(r.P(0, 0), P0(0, 0));
  Centres G;
  const double f0 = sgbot::layout::cost(t, w, 1.0, 0.05, P0.cwiseMax(lo).cwiseMin(hi), nullptr, {}, &G);
  EXPECT_LT(r.cost, f0);
}

TEST(LayoutTerms, BadIndicesAndLengthsThrow) {
  Terms t = all_terms();
  t.order_a[0] = 5;
  EXPECT_THROW(sgbot::layout::check_terms(t), std::invalid_argument);
  t = all_terms();
  t.pair_gap_x.pop_back();
  EXPECT_THROW(sgbot::layout::check_terms(t), std::invalid_argument);
  t = all_terms();
  t.order_axis[0] = 2;
  EXPECT_THROW(sgbot::layout::check_terms(t), std::invalid_argument);
  EXPECT_NO_THROW(sgbot::layout::check_terms(all_terms()));
}

}  // namespace
