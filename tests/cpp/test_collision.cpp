#include "oracle.hpp"

#include "sgbot/collision.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace sgbot {
namespace {

Points3 box_corners(double hx, double hy, double hz) {
  Points3 p(8, 3);
  for (int i = 0; i < 8; ++i) p.row(i) << (i & 1 ? hx : -hx), (i & 2 ? hy : -hy), (i & 4 ? hz : -hz);
  return p;
}

Points3 sphere_points(double r, int n) {
  Points3 p(n, 3);
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / n, rho = std::sqrt(1 - z * z);
    p.row(i) << r * rho * std::cos(golden * i), r * rho * std::sin(golden * i), r * z;
  }
  return p;
}

Transform shifted(double x, double y = 0.0, double z = 0.0) {
  return test::pose(0, 0, 0, Eigen::Vector3d(x, y, z));
}

TEST(ConvexHull, BoxHullIsExact) {
  const Points3 corners = box_corners(0.1, 0.2, 0.3);
  Points3 with_inner(20, 3);
  with_inner << corners, test::random_cloud(12, 70, 0.09);
  const ConvexHull hull(view_points(with_inner.data(), with_inner.rows()));
  EXPECT_EQ(hull.vertices().rows(), 8);  // interior points are not hull vertices
  EXPECT_EQ(hull.triangles().size(), 12u * 3u);
  EXPECT_NEAR(hull.volume(), 0.2 * 0.4 * 0.6, 1e-12);
}

TEST(ConvexHull, BoxDistancesMatchAnalyticValues) {
  const Points3 c = box_corners(0.05, 0.05, 0.05);
  const ConvexHull a(view_points(c.data(), 8));
  EXPECT_TRUE(a.collide(Transform::Identity(), a, shifted(0.09)));
  EXPECT_FALSE(a.collide(Transform::Identity(), a, shifted(0.11)));
  EXPECT_NEAR(a.distance(Transform::Identity(), a, shifted(0.13)), 0.03, 1e-6);
  EXPECT_NEAR(a.distance(Transform::Identity(), a, shifted(0.13, 0.14)), std::hypot(0.03, 0.04), 1e-6);
  EXPECT_EQ(a.distance(Transform::Identity(), a, shifted(0.05)), 0.0);
  // Rotated 45 degrees about z: the corner reaches 0.05 * sqrt(2).
  const Transform turned =
      test::pose(0, 0, M_PI / 4, Eigen::Vector3d(0.05 + 0.05 * std::sqrt(2.0) + 0.01, 0, 0));
  EXPECT_NEAR(a.distance(Transform::Identity(), a, turned), 0.01, 1e-6);
}

TEST(ConvexHull, SphereDistancesMatchAnalyticValues) {
  const Points3 s = sphere_points(0.05, 2000);
  const ConvexHull a(view_points(s.data(), s.rows()));
  // A polytope inscribed in the sphere: distances are the analytic value up to the facet sag.
  EXPECT_NEAR(a.distance(Transform::Identity(), a, shifted(0.2)), 0.1, 1e-3);
  EXPECT_TRUE(a.collide(Transform::Identity(), a, shifted(0.09)));
  EXPECT_FALSE(a.collide(Transform::Identity(), a, shifted(0.101)));
  EXPECT_NEAR(a.volume(), 4.0 / 3.0 * M_PI * std::pow(0.05, 3), 0.01 * 4.0 / 3.0 * M_PI * std::pow(0.05, 3));
}

TEST(ConvexHull, RejectsFlatInput) {
  Points3 flat = test::random_cloud(50, 71);
  flat.col(2).setZero();
  EXPECT_THROW(ConvexHull(view_points(flat.data(), flat.rows())), std::invalid_argument);
  const Points3 three = test::random_cloud(3, 72);
  EXPECT_THROW(ConvexHull(view_points(three.data(), 3)), std::invalid_argument);
}

}  // namespace
}  // namespace sgbot
