// Depth image -> 3-D points, optionally split per instance label in one pass.
//
// Pixel convention (OpenCV): pixel (u, v) -- column u, row v -- has its centre at image coordinates
// (u, v), so a point is X = (u - cx - s*Y') z / fx with Y' = (v - cy) z / fy, in the camera frame
// (x right, y down, z forward), metres. A renderer that puts pixel centres at (u + 0.5, v + 0.5)
// (e.g. PyBullet with cx = W / 2) needs cx - 0.5, cy - 0.5 here.
#pragma once

#include "sgbot/types.hpp"

#include <cstdint>
#include <optional>
#include <vector>

namespace sgbot {

struct BackprojectOptions {
  double depth_min = 0.2;  ///< metres; pixels with depth outside [depth_min, depth_max] are dropped
  double depth_max = 1.8;
  double depth_scale = 1.0;  ///< metres per depth unit (0.001 for uint16 millimetres)
  /// Optional camera pose; points are returned in the world frame when given.
  std::optional<Transform> T_world_camera;
  /// With labels: drop pixels whose (2r+1) x (2r+1) window holds another label (or background), which
  /// removes the "flying pixels" that straddle depth discontinuities at mask borders. 0 keeps all.
  int erode_pixels = 0;
};

/// A depth image view: row-major `height x width`, element type float32 (metres, times depth_scale)
/// or uint16 (units of depth_scale metres). Exactly one of f32 / u16 is set.
struct DepthView {
  const float* f32 = nullptr;
  const std::uint16_t* u16 = nullptr;
  int height = 0;
  int width = 0;
};

/// Validates K (3x3, finite, fx > 0, fy > 0, last row 0 0 1) and the options; throws
/// std::invalid_argument naming the culprit.
void check_backproject_inputs(const DepthView& depth, const Eigen::Matrix3d& K,
                              const BackprojectOptions& options);

/// All valid pixels of `depth` in row-major pixel order, (N, 3).
Points3 backproject(const DepthView& depth, const Eigen::Matrix3d& K, const BackprojectOptions& options);

/// Per-label clouds in one buffer: the points of labels[k] are rows offsets[k] .. offsets[k+1] of
/// `points`. One allocation for all instances, so callers can hand out views without copying.
struct InstanceClouds {
  Points3 points;
  std::vector<std::int32_t> labels;  ///< ascending
  std::vector<Index> offsets;        ///< labels.size() + 1 row offsets
};

/// Per-label clouds from one pass over `depth` and `labels` (row-major int32, same size).
/// Negative labels and those in `ignore_labels` are background: never returned, and they count as
/// "another label" for erosion. Labels come back sorted ascending, each cloud in pixel order; a label
/// whose pixels are all invalid or eroded is omitted.
InstanceClouds backproject_instances(const DepthView& depth, const std::int32_t* labels,
                                     const Eigen::Matrix3d& K, const BackprojectOptions& options,
                                     const std::vector<std::int32_t>& ignore_labels = {});

}  // namespace sgbot
