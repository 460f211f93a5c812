#include "oracle.hpp"

#include "sgbot/backproject.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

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
  for (int i = 0; i < H * W; ++i)
    depth[static_cast<std::size_t>(i)] = 0.3f + 0.001f * static_cast<float>(i % 997);
  depth[5] = 0.0f;           // invalid
  depth[6] = std::nanf("");  // invalid
  depth[7] = 5.0f;           // out of range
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
  labels[0] = 9;                                                                    // ignored below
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

// Oracle: the per-label clouds are exactly the rows of the plain cloud at that label's pixels, in pixel
// order, for float and uint16 depth, camera and world frames, holes (0, NaN, inf) and ignored labels.
TEST(Backproject, InstancesAreThePlainCloudSplitByLabel) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> metres(0.0f, 2.2f);
  std::uniform_int_distribution<int> label(-1, 5), coin(0, 9);
  for (int trial = 0; trial < 6; ++trial) {
    const int H = 23 + trial, W = 31 + 3 * trial;
    const std::size_t n = static_cast<std::size_t>(H * W);
    std::vector<float> f32(n);
    std::vector<std::uint16_t> u16(n);
    std::vector<std::int32_t> labels(n);
    for (std::size_t i = 0; i < n; ++i) {
      const int roll = coin(rng);
      f32[i] = roll == 0 ? std::nanf("") : roll == 1 ? INFINITY : metres(rng);
      u16[i] = std::isfinite(f32[i]) ? static_cast<std::uint16_t>(f32[i] * 1000.0f) : 0;
      // Runs of one label along a row, as in a real mask image, with isolated other labels.
      labels[i] = (i % 7 == 0 || i == 0) ? label(rng) : (coin(rng) == 0 ? label(rng) : labels[i - 1]);
    }
    for (const bool millimetres : {false, true})
      for (const bool world : {false, true}) {
        BackprojectOptions o;
        o.depth_scale = millimetres ? 0.001 : 1.0;
        if (world) o.T_world_camera = test::pose(0.2, -0.1, 0.4, Eigen::Vector3d(0.3, -0.2, 1.0));
        const DepthView view =
            millimetres ? DepthView{nullptr, u16.data(), H, W} : DepthView{f32.data(), nullptr, H, W};
        const Points3 all = backproject(view, intrinsics(), o);
        std::map<std::int32_t, std::vector<Index>> rows_of;  // label -> rows of `all`, pixel order
        Index row = 0;
        for (std::size_t i = 0; i < n; ++i) {
          const double z = millimetres ? u16[i] * o.depth_scale : static_cast<double>(f32[i]);
          if (!(z >= o.depth_min && z <= o.depth_max)) continue;
          if (labels[i] >= 0 && labels[i] != 2) rows_of[labels[i]].push_back(row);
          ++row;
        }
        ASSERT_EQ(row, all.rows());
        const InstanceClouds clouds = backproject_instances(view, labels.data(), intrinsics(), o, {2});
        ASSERT_EQ(clouds.labels.size(), rows_of.size());
        std::size_t k = 0;
        for (const auto& [l, rows] : rows_of) {
          ASSERT_EQ(clouds.labels[k], l);
          ASSERT_EQ(clouds.offsets[k + 1] - clouds.offsets[k], static_cast<Index>(rows.size()));
          for (std::size_t r = 0; r < rows.size(); ++r)
            ASSERT_TRUE(clouds.points.row(clouds.offsets[k] + static_cast<Index>(r)) == all.row(rows[r]))
                << "label " << l << " point " << r << " (trial " << trial << ")";
          ++k;
        }
      }
  }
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
