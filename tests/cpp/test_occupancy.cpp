#include "oracle.hpp"

#include "sgbot/occupancy.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace sgbot {
namespace {

double brute_distance(const Points3& a, const Points3& b, int dim) {
  double best = INFINITY;
  for (Index i = 0; i < a.rows(); ++i)
    best = std::min(best, test::brute_nearest(b, a.row(i).transpose(), dim).second);
  return std::sqrt(best);
}

TEST(Occupancy, DistanceMatrixMatchesBruteForce) {
  std::vector<Points3> others, goals;
  for (int j = 0; j < 5; ++j) {
    Points3 c = test::random_cloud(300, 40 + static_cast<std::uint32_t>(j), 0.05);
    c.col(0).array() += 0.12 * j;
    c.col(2).array() += 0.3 * (j % 2);  // lifted: far in 3-D, near when projected
    others.push_back(c);
  }
  for (int i = 0; i < 3; ++i) {
    Points3 c = test::random_cloud(400, 50 + static_cast<std::uint32_t>(i), 0.04);
    c.col(0).array() += 0.2 * i + 0.05;
    goals.push_back(c);
  }
  std::vector<PointsView> o, g;
  for (const auto& c : others) o.emplace_back(c.data(), c.rows(), 3);
  for (const auto& c : goals) g.emplace_back(c.data(), c.rows(), 3);
  for (const bool projected : {true, false}) {
    for (const double bound : {static_cast<double>(INFINITY), 0.05}) {
      const OccupancyIndex index(o, projected, bound);
      std::vector<char> skip(g.size() * o.size(), 0);
      skip[1] = 1;
      const auto d = index.distance_matrix(g, skip, 2);
      for (std::size_t i = 0; i < g.size(); ++i)
        for (std::size_t j = 0; j < o.size(); ++j) {
          const double expected = brute_distance(goals[i], others[j], projected ? 2 : 3);
          const double got = d[i * o.size() + j];
          if (skip[i * o.size() + j] || expected >= bound)
            EXPECT_TRUE(std::isinf(got));
          else
            EXPECT_NEAR(got, expected, 1e-12);
        }
    }
  }
}

TEST(Occupancy, EmptyCloudsAreInfinitelyFar) {
  const Points3 empty(0, 3), c = test::random_cloud(10, 60);
  const OccupancyIndex index({view_points(empty.data(), 0), view_points(c.data(), c.rows())}, true, INFINITY);
  EXPECT_TRUE(std::isinf(index.distance(view_points(c.data(), c.rows()), 0)));
  EXPECT_TRUE(std::isinf(index.distance(view_points(empty.data(), 0), 1)));
  EXPECT_EQ(index.distance(view_points(c.data(), c.rows()), 1), 0.0);
}

}  // namespace
}  // namespace sgbot
