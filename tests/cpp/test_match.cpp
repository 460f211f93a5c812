#include "oracle.hpp"

#include "sgbot/match.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace sgbot {
namespace {

std::vector<Eigen::Matrix3d> paper_grid() {
  return euler_grid_rotations({-M_PI, -M_PI / 2, 0.0, M_PI / 2, M_PI});
}

TEST(Seeds, PaperGridHoldsTwentyFourDistinctRotations) {
  const auto grid = paper_grid();
  EXPECT_EQ(grid.size(), 125u);
  EXPECT_EQ(distinct_rotations(grid).size(), 24u);  // the rotation group of the cube
  std::vector<double> open;
  for (int k = 0; k < 5; ++k) open.push_back(-M_PI + 2 * M_PI * k / 5);
  EXPECT_EQ(distinct_rotations(euler_grid_rotations(open)).size(), 125u);
  EXPECT_EQ(yaw_rotations(20, true).size(), 40u);
}

TEST(Match, RecoversKnownTransformsOfAPartialView) {
  const Points3 Q0 = test::blob(2048, 31);
  MatchOptions o;
  for (int trial = 0; trial < 6; ++trial) {
    const Transform T = test::pose(0.7 * trial - 1.5, 0.4 * trial - 1.0, 1.1 * trial - 2.5,
                                   Eigen::Vector3d(0.1 * trial, -0.05, 0.2));
    // P: the +z half of the object at its initial pose (so Q = T P), with a little noise.
    Points3 half(Q0.rows(), 3);
    Index n = 0;
    std::mt19937 rng(static_cast<std::uint32_t>(trial));
    std::normal_distribution<double> noise(0.0, 0.0005);
    for (Index i = 0; i < Q0.rows() && n < 1000; ++i)
      if (Q0(i, 2) > 0.0) half.row(n++) = Q0.row(i) + Eigen::RowVector3d(noise(rng), noise(rng), noise(rng));
    half.conservativeResize(n, 3);
    const Points3 P = test::apply(T.inverse(), half);
    const MatchResult r =
        match(view_points(P.data(), P.rows()), view_points(Q0.data(), Q0.rows()), paper_grid(), o);
    const Points3 moved = test::apply(r.T, P);
    EXPECT_LT((moved - half).rowwise().norm().mean(), 0.003) << "trial " << trial;
    EXPECT_GT(r.inlier_fraction, 0.95);
    EXPECT_EQ(r.seeds_tried, 24);
  }
}

TEST(Match, IdenticalForOneAndTwoThreads) {
  const Points3 Q = test::blob(1500, 32);
  const Points3 P = test::apply(test::pose(0.3, 2.0, -1.0, Eigen::Vector3d(0.05, 0.0, 0.1)), Q.topRows(700));
  MatchOptions one, two;
  two.num_threads = 2;
  const auto a = match(view_points(P.data(), P.rows()), view_points(Q.data(), Q.rows()), paper_grid(), one);
  const auto b = match(view_points(P.data(), P.rows()), view_points(Q.data(), Q.rows()), paper_grid(), two);
  EXPECT_EQ(a.T, b.T);
  EXPECT_EQ(a.seed_index, b.seed_index);
  EXPECT_EQ(a.iterations, b.iterations);
  const auto batch =
      match_batch({view_points(P.data(), P.rows()), view_points(P.data(), P.rows())},
                  {view_points(Q.data(), Q.rows()), view_points(Q.data(), Q.rows())}, paper_grid(), two);
  EXPECT_EQ(batch[0].T, a.T);
  EXPECT_EQ(batch[1].T, a.T);
}

TEST(Match, IdenticalForAnyThreadCountWithHelpers) {
  // 2-6 threads on 3 refined seeds: workers without a seed help the others chunk by chunk, in
  // whatever order the scheduler gives; the result must not change, run after run.
  for (std::uint32_t trial = 0; trial < 4; ++trial) {
    const Points3 Q = test::blob(2048, 40 + trial);
    const Points3 P =
        test::apply(test::pose(0.5 * trial, 1.0 - trial, 0.3, Eigen::Vector3d(0.02, 0.01, -0.03)),
                    Q.topRows(900 + 50 * trial));
    MatchOptions one;
    const auto a = match(view_points(P.data(), P.rows()), view_points(Q.data(), Q.rows()), paper_grid(), one);
    for (int threads = 2; threads <= 6; ++threads)
      for (int repeat = 0; repeat < 3; ++repeat) {
        MatchOptions many;
        many.num_threads = threads;
        const auto b =
            match(view_points(P.data(), P.rows()), view_points(Q.data(), Q.rows()), paper_grid(), many);
        ASSERT_EQ(a.T, b.T) << "trial " << trial << ", " << threads << " threads";
        ASSERT_EQ(a.score, b.score);
        ASSERT_EQ(a.iterations, b.iterations);
      }
  }
}

TEST(Match, DegenerateInputsAreErrorsOrWellDefined) {
  const Points3 Q = test::blob(100, 33);
  const Points3 empty(0, 3);
  MatchOptions o;
  EXPECT_THROW(match(view_points(empty.data(), 0), view_points(Q.data(), Q.rows()), paper_grid(), o),
               std::invalid_argument);
  EXPECT_THROW(match(view_points(Q.data(), Q.rows()), view_points(Q.data(), Q.rows()), {}, o),
               std::invalid_argument);
  o.max_correspondence_distance = -1.0;
  EXPECT_THROW(match(view_points(Q.data(), Q.rows()), view_points(Q.data(), Q.rows()), paper_grid(), o),
               std::invalid_argument);
  // One point: nothing to solve, the result is the centroid alignment of the first seed.
  MatchOptions ok;
  const Points3 one = Q.topRows(1);
  const auto r = match(view_points(one.data(), 1), view_points(Q.data(), Q.rows()), paper_grid(), ok);
  EXPECT_TRUE(r.T.allFinite());
}

}  // namespace
}  // namespace sgbot
