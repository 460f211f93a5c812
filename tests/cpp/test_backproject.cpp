#include "oracle.hpp"

#include "sgbot/backproject.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace sgbot {
namespace {

Eigen::Matrix3d intrinsics() {
  Eigen::Matrix3d K;
  K << 500.0, 0.0, 31.5, 0.0, 480.0, 23.5, 0.0, 0.0, 1.0;
  return K;
}

TEST(Backproject, MatchesPinholeFormula) {
  const int H = 48, W = 64;
  std::vector<float> depth(static_cast<std::size_t>(H * W));
  for (int i = 0; i < H * W; ++i) depth[static_cast<std::size_t>(i)] = 0.3f + 0.001f * static_cast<float>(i % 997);
  depth[5] = 0.0f;                // invalid
  depth[6] = std::nanf("");       // invalid
  depth[7] = 5.0f;                // out of range
  const Eigen::Matrix3d K = intrinsics();
  BackprojectOptions o;
  const Transform T = test::pose(0.1, -0.2, 0.3, Eigen::Vector3d(0.1, 0.2, 0.3));
  o.T_world_camera = T;
  const Points3 pts = backproject(DepthView{depth.data(), nullptr, H, W}, K, o);
  ASSERT_EQ(pts.rows(), H * W - 3);
  Index k = 0;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const double z = depth[static_cast<std::size_t>(v * W + u)];
      if (!(z >= 0.2 && z <= 1.8)) continue;
      const Eigen::Vector3d cam((u - K(0, 2)) / K(0, 0) * z, (v - K(1, 2)) / K(1, 1) * z, z);
      const Eigen::Vector3d world = T.topLeftCorner<3, 3>() * cam + T.topRightCorner<3, 1>();
      EXPECT_LT((pts.row(k++).transpose() - world).norm(), 1e-6);
    }
}

TEST(Backproject, Uint16MillimetresWithScale) {
  std::vector<std::uint16_t> depth = {500, 0, 1000, 2500};
  BackprojectOptions o;
  o.depth_scale = 0.001;
  const Points3 pts = backproject(DepthView{nullptr, depth.data(), 2, 2}, intrinsics(), o);
  ASSERT_EQ(pts.rows(), 2);  // 0 is invalid, 2.5 m is out of range
  EXPECT_NEAR(pts(0, 2), 0.5, 1e-12);
  EXPECT_NEAR(pts(1, 2), 1.0, 1e-12);
}

TEST(Backproject, InstancesSplitAndErode) {
  const int H = 30, W = 40;
  std::vector<float> depth(static_cast<std::size_t>(H * W), 1.0f);
  std::vector<std::int32_t> labels(depth.size(), -1);
  for (int v = 5; v < 15; ++v)
    for (int u = 5; u < 15; ++u) labels[static_cast<std::size_t>(v * W + u)] = 7;  // 10x10 square
  for (int v = 0; v < H; ++v)
    for (int u = 25; u < 40; ++u) labels[static_cast<std::size_t>(v * W + u)] = 3;  // touches the image edge
  labels[0] = 9;  // ignored below
  BackprojectOptions o;
  const DepthView view{depth.data(), nullptr, H, W};
  auto clouds = backproject_instances(view, labels.data(), intrinsics(), o, {9});
  ASSERT_EQ(clouds.labels, (std::vector<std::int32_t>{3, 7}));  // ascending
  EXPECT_EQ(clouds.offsets, (std::vector<Index>{0, 30 * 15, 30 * 15 + 100}));
  EXPECT_EQ(clouds.points.rows(), 30 * 15 + 100);
  o.erode_pixels = 1;
  clouds = backproject_instances(view, labels.data(), intrinsics(), o, {9});
  // One ring removed on all sides of the square; the image border does not count as another label,
  // so the strip loses only the column facing the background.
  EXPECT_EQ(clouds.offsets, (std::vector<Index>{0, 30 * 14, 30 * 14 + 64}));
}

TEST(Backproject, RejectsSingularIntrinsicsAndBadRange) {
  std::vector<float> depth(4, 1.0f);
  const DepthView view{depth.data(), nullptr, 2, 2};
  Eigen::Matrix3d K = intrinsics();
  K(0, 0) = 0.0;
  EXPECT_THROW(backproject(view, K, {}), std::invalid_argument);
  BackprojectOptions o;
  o.depth_min = 2.0;
  o.depth_max = 1.0;
  EXPECT_THROW(backproject(view, intrinsics(), o), std::invalid_argument);
}

}  // namespace
}  // namespace sgbot
