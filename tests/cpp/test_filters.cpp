#include "oracle.hpp"

#include "sgbot/filters.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <map>

namespace sgbot {
namespace {

TEST(VoxelDownsample, MatchesReferenceCentroidsInFirstSeenOrder) {
  const Points3 cloud = test::random_cloud(5000, 21, 0.3);
  const double voxel = 0.05;
  // Reference: group by floor(p / voxel) with a std::map, remember first appearance.
  std::map<std::array<std::int64_t, 3>, std::pair<Eigen::Vector4d, Index>> groups;
  for (Index i = 0; i < cloud.rows(); ++i) {
    std::array<std::int64_t, 3> key;
    for (int d = 0; d < 3; ++d)
      key[static_cast<std::size_t>(d)] = static_cast<std::int64_t>(std::floor(cloud(i, d) / voxel));
    auto [it, inserted] = groups.emplace(key, std::make_pair(Eigen::Vector4d::Zero().eval(), i));
    it->second.first += Eigen::Vector4d(cloud(i, 0), cloud(i, 1), cloud(i, 2), 1.0);
  }
  std::vector<std::pair<Index, Eigen::Vector3d>> expected;
  for (const auto& [key, value] : groups)
    expected.emplace_back(value.second, value.first.head<3>() / value.first[3]);
  std::sort(expected.begin(), expected.end(), [](const auto& a, const auto& b) { return a.first < b.first; });

  const Points3 out = voxel_downsample(view_points(cloud.data(), cloud.rows()), voxel);
  ASSERT_EQ(out.rows(), static_cast<Index>(expected.size()));
  for (Index v = 0; v < out.rows(); ++v)
    EXPECT_LT((out.row(v).transpose() - expected[static_cast<std::size_t>(v)].second).norm(), 1e-12);
}

TEST(VoxelDownsample, RejectsBadVoxelSize) {
  const Points3 cloud = test::random_cloud(10, 22);
  EXPECT_THROW(voxel_downsample(view_points(cloud.data(), cloud.rows()), -0.1), std::invalid_argument);
  EXPECT_THROW(voxel_downsample(view_points(cloud.data(), cloud.rows()), 0.0), std::invalid_argument);
  EXPECT_THROW(voxel_downsample(view_points(cloud.data(), cloud.rows()), NAN), std::invalid_argument);
  EXPECT_THROW(voxel_downsample(view_points(cloud.data(), cloud.rows()), 1e-300), std::invalid_argument);
}

TEST(StatisticalOutliers, DropsFarPointsLikeTheDefinition) {
  Points3 cloud = test::random_cloud(500, 23, 0.05);
  cloud.row(10) << 1.0, 1.0, 1.0;  // two obvious outliers
  cloud.row(20) << -1.0, 0.5, 0.2;
  const OutlierResult r = remove_statistical_outliers(view_points(cloud.data(), cloud.rows()), 8, 2.0, 2);
  EXPECT_EQ(std::count(r.kept.begin(), r.kept.end(), 10), 0);
  EXPECT_EQ(std::count(r.kept.begin(), r.kept.end(), 20), 0);
  // Brute-force statistic for one kept point.
  std::vector<double> d;
  for (Index j = 0; j < cloud.rows(); ++j) d.push_back((cloud.row(j) - cloud.row(0)).norm());
  std::sort(d.begin(), d.end());
  double mean = 0;
  for (int j = 1; j <= 8; ++j) mean += d[static_cast<std::size_t>(j)];
  EXPECT_NEAR(r.mean_distance[0], mean / 8, 1e-12);
  EXPECT_EQ(r.points.rows(), static_cast<Index>(r.kept.size()));
}

TEST(FarthestPointSampling, MatchesGreedyDefinition) {
  const Points3 cloud = test::random_cloud(300, 24);
  const auto order = farthest_point_sampling(view_points(cloud.data(), cloud.rows()), 40, 5);
  ASSERT_EQ(order.size(), 40u);
  EXPECT_EQ(order[0], 5);
  for (std::size_t s = 1; s < order.size(); ++s) {
    // The chosen point maximises the distance to the chosen set.
    double best = -1;
    for (Index i = 0; i < cloud.rows(); ++i) {
      double m = INFINITY;
      for (std::size_t j = 0; j < s; ++j) m = std::min(m, (cloud.row(i) - cloud.row(order[j])).squaredNorm());
      best = std::max(best, m);
    }
    double chosen = INFINITY;
    for (std::size_t j = 0; j < s; ++j)
      chosen = std::min(chosen, (cloud.row(order[s]) - cloud.row(order[j])).squaredNorm());
    EXPECT_DOUBLE_EQ(chosen, best);
  }
}

TEST(FarthestPointSampling, RepeatsWhenAskedForMoreThanN) {
  const Points3 cloud = test::random_cloud(4, 25);
  const auto order = farthest_point_sampling(view_points(cloud.data(), cloud.rows()), 10, 0);
  ASSERT_EQ(order.size(), 10u);
  for (std::size_t s = 4; s < 10; ++s) EXPECT_EQ(order[s], order[s % 4]);
}

}  // namespace
}  // namespace sgbot
