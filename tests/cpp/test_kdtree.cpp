#include "oracle.hpp"

#include "sgbot/kdtree.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

namespace sgbot {
namespace {

TEST(KDTree, KnnMatchesBruteForce) {
  const Points3 cloud = test::random_cloud(3000, 11);
  const Points3 queries = test::random_cloud(200, 12, 1.2);
  const KDTree tree(view_points(cloud.data(), cloud.rows()));
  std::vector<double> d;
  std::vector<Index> idx;
  const int k = 5;
  tree.query(view_points(queries.data(), queries.rows()), k, INFINITY, 2, d, idx);
  for (Index i = 0; i < queries.rows(); ++i) {
    std::vector<std::pair<double, Index>> all;
    for (Index j = 0; j < cloud.rows(); ++j) all.emplace_back((cloud.row(j) - queries.row(i)).norm(), j);
    std::partial_sort(all.begin(), all.begin() + k, all.end());
    for (int j = 0; j < k; ++j) {
      EXPECT_EQ(idx[static_cast<std::size_t>(i * k + j)], all[static_cast<std::size_t>(j)].second);
      EXPECT_NEAR(d[static_cast<std::size_t>(i * k + j)], all[static_cast<std::size_t>(j)].first, 1e-12);
    }
  }
}

TEST(KDTree, RadiusMatchesBruteForce) {
  const Points3 cloud = test::random_cloud(2000, 13);
  const Points3 queries = test::random_cloud(100, 14);
  const KDTree tree(view_points(cloud.data(), cloud.rows()));
  std::vector<Index> idx, offsets;
  std::vector<double> d;
  const double r = 0.15;
  tree.query_radius(view_points(queries.data(), queries.rows()), r, true, 1, idx, d, offsets);
  for (Index i = 0; i < queries.rows(); ++i) {
    std::vector<Index> expected;
    for (Index j = 0; j < cloud.rows(); ++j)
      if ((cloud.row(j) - queries.row(i)).norm() < r) expected.push_back(j);
    std::vector<Index> got(idx.begin() + offsets[static_cast<std::size_t>(i)],
                           idx.begin() + offsets[static_cast<std::size_t>(i) + 1]);
    for (std::size_t j = 1; j < got.size(); ++j)
      EXPECT_LE(d[static_cast<std::size_t>(offsets[static_cast<std::size_t>(i)]) + j - 1],
                d[static_cast<std::size_t>(offsets[static_cast<std::size_t>(i)]) + j]);
    std::sort(got.begin(), got.end());
    EXPECT_EQ(got, expected);
  }
}

TEST(KDTree, MissingNeighboursAreMarked) {
  const Points3 cloud = test::random_cloud(3, 15);
  const KDTree tree(view_points(cloud.data(), cloud.rows()));
  const Points3 q = Points3::Zero(1, 3);
  std::vector<double> d;
  std::vector<Index> idx;
  tree.query(view_points(q.data(), 1), 5, INFINITY, 1, d, idx);
  EXPECT_EQ(idx[3], -1);
  EXPECT_TRUE(std::isinf(d[4]));
  tree.query(view_points(q.data(), 1), 1, 1e-9, 1, d, idx);
  EXPECT_EQ(idx[0], -1);
}

TEST(KDTree, RejectsNonFinitePoints) {
  Points3 cloud = test::random_cloud(10, 16);
  cloud(3, 1) = std::nan("");
  EXPECT_THROW(KDTree(view_points(cloud.data(), cloud.rows())), std::invalid_argument);
}

}  // namespace
}  // namespace sgbot
