#include "oracle.hpp"

#include "sgbot/bucket_grid.hpp"

#include <gtest/gtest.h>

namespace sgbot {
namespace {

TEST(BucketGrid, ExactNearestMatchesBruteForce3D) {
  const Points3 cloud = test::blob(2000, 1);
  const BucketGrid<3> grid(cloud.data(), cloud.rows(), 3);
  const Points3 queries = test::random_cloud(500, 2, 0.12);
  for (Index i = 0; i < queries.rows(); ++i) {
    const Eigen::Vector3d x = queries.row(i).transpose();
    const auto [index, d2] = test::brute_nearest(cloud, x);
    const auto hit = grid.nearest_slot(x, std::numeric_limits<double>::infinity());
    ASSERT_GE(hit.index, 0);
    EXPECT_EQ(grid.original_index(hit.index), index);
    EXPECT_DOUBLE_EQ(hit.distance_sq, d2);
  }
}

TEST(BucketGrid, BoundedSearchReportsOnlyCloserPoints) {
  const Points3 cloud = test::blob(1500, 3);
  const BucketGrid<3> grid(cloud.data(), cloud.rows(), 3);
  const Points3 queries = test::random_cloud(500, 4, 0.12);
  const double bound = 0.01 * 0.01;
  for (Index i = 0; i < queries.rows(); ++i) {
    const Eigen::Vector3d x = queries.row(i).transpose();
    const auto [index, d2] = test::brute_nearest(cloud, x);
    const auto hit = grid.nearest_slot(x, bound);
    if (d2 < bound) {
      ASSERT_GE(hit.index, 0);
      EXPECT_EQ(grid.original_index(hit.index), index);
    } else {
      EXPECT_EQ(hit.index, -1);
    }
  }
}

TEST(BucketGrid, AnyHintGivesTheSameExactAnswer) {
  const Points3 cloud = test::blob(1000, 5);
  const BucketGrid<3> grid(cloud.data(), cloud.rows(), 3);
  const Points3 queries = test::random_cloud(200, 6, 0.1);
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::int32_t> any_slot(0, static_cast<std::int32_t>(cloud.rows() - 1));
  for (Index i = 0; i < queries.rows(); ++i) {
    const Eigen::Vector3d x = queries.row(i).transpose();
    const auto plain = grid.nearest_slot(x, 0.02 * 0.02);
    const auto hinted = grid.nearest_slot(x, 0.02 * 0.02, any_slot(rng));
    EXPECT_EQ(plain.index, hinted.index);
    if (plain.index >= 0) {  // the true neighbour as its own hint is returned, not lost
      EXPECT_EQ(grid.nearest_slot(x, 0.02 * 0.02, plain.index).index, plain.index);
    }
  }
}

TEST(BucketGrid, ProjectedNearestUsesOnlyXY) {
  const Points3 cloud = test::random_cloud(800, 8, 0.2);
  const BucketGrid<2> grid(cloud.data(), cloud.rows(), 3);
  const Points3 queries = test::random_cloud(300, 9, 0.3);
  for (Index i = 0; i < queries.rows(); ++i) {
    const Eigen::Vector3d x = queries.row(i).transpose();
    const auto [index, d2] = test::brute_nearest(cloud, x, 2);
    const auto hit = grid.nearest_slot(x.head<2>(), std::numeric_limits<double>::infinity());
    EXPECT_EQ(grid.original_index(hit.index), index);
    EXPECT_NEAR(hit.distance_sq, d2, 1e-15);
  }
}

TEST(BucketGrid, EmptyAndSinglePointClouds) {
  const BucketGrid<3> empty(nullptr, 0, 3);
  EXPECT_EQ(empty.nearest_slot(Eigen::Vector3d::Zero(), 1.0).index, -1);
  const double one[3] = {1.0, 2.0, 3.0};
  const BucketGrid<3> single(one, 1, 3);
  const auto hit = single.nearest_slot(Eigen::Vector3d::Zero(), std::numeric_limits<double>::infinity());
  EXPECT_EQ(hit.index, 0);
  EXPECT_DOUBLE_EQ(hit.distance_sq, 14.0);
}

}  // namespace
}  // namespace sgbot
