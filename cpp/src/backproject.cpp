#include "sgbot/backproject.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <type_traits>
#include <unordered_map>

namespace sgbot {

void require_finite(const PointsView& points, const char* name) {
  const double* p = points.data();
  const Index n = points.rows() * 3;
  for (Index i = 0; i < n; ++i) {
    if (!std::isfinite(p[i])) {
      std::ostringstream msg;
      msg << name << " must be finite; point " << i / 3 << " has a NaN or infinite coordinate";
      throw std::invalid_argument(msg.str());
    }
  }
}

void require_rigid(const Transform& T, const char* name) {
  if (!T.allFinite()) throw std::invalid_argument(std::string(name) + " must be finite");
  if ((T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9)
    throw std::invalid_argument(std::string(name) +
                                " must be a 4x4 rigid transform with last row [0, 0, 0, 1]");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0.0)
    throw std::invalid_argument(
        std::string(name) +
        " must be a rigid transform: its 3x3 block must be a rotation (orthonormal, det +1)");
}

void check_backproject_inputs(const DepthView& depth, const Eigen::Matrix3d& K,
                              const BackprojectOptions& options) {
  if ((depth.f32 == nullptr) == (depth.u16 == nullptr))
    throw std::invalid_argument("depth must be float32 (metres) or uint16 (units of depth_scale)");
  if (depth.height <= 0 || depth.width <= 0)
    throw std::invalid_argument("depth must be a non-empty (H, W) image");
  if (!K.allFinite()) throw std::invalid_argument("K must be finite");
  if (!(K(0, 0) > 0.0) || !(K(1, 1) > 0.0))
    throw std::invalid_argument("K must have positive focal lengths K[0,0] (fx) and K[1,1] (fy)");
  if (K(1, 0) != 0.0 || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) != 1.0)
    throw std::invalid_argument("K must be upper triangular with K[2] = [0, 0, 1]");
  if (!std::isfinite(options.depth_min) || !std::isfinite(options.depth_max) || options.depth_min < 0.0 ||
      options.depth_max <= options.depth_min)
    throw std::invalid_argument("depth_range must be finite with 0 <= min < max (metres)");
  if (!(options.depth_scale > 0.0) || !std::isfinite(options.depth_scale))
    throw std::invalid_argument("depth_scale must be a positive finite number of metres per unit");
  if (options.erode_pixels < 0 || options.erode_pixels > 64)
    throw std::invalid_argument("erode_pixels must be in [0, 64]");
  if (options.T_world_camera) require_rigid(*options.T_world_camera, "T_world_camera");
}

namespace {

// Maps pixels to camera-frame (or world-frame) points: the inverse of K applied to (u, v, 1) times z.
// `World` is a template flag so that the per-pixel loop carries no branch for it.
struct Unprojector {
  double fx_inv, fy_inv, cx, cy, skew;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Unprojector(const Eigen::Matrix3d& K, const BackprojectOptions& o)
      : fx_inv(1.0 / K(0, 0)), fy_inv(1.0 / K(1, 1)), cx(K(0, 2)), cy(K(1, 2)), skew(K(0, 1)) {
    if (o.T_world_camera) {
      R = o.T_world_camera->topLeftCorner<3, 3>();
      t = o.T_world_camera->topRightCorner<3, 1>();
    }
  }
  double row_y(int v) const { return (v - cy) * fy_inv; }
  template <bool World>
  void put(int u, double y, double z, double* out) const {
    const double x = (u - cx - skew * y) * fx_inv;
    if constexpr (World) {
      const Eigen::Vector3d p = R * Eigen::Vector3d(x * z, y * z, z) + t;
      out[0] = p[0];
      out[1] = p[1];
      out[2] = p[2];
    } else {
      out[0] = x * z;
      out[1] = y * z;
      out[2] = z;
    }
  }
};

// Depth in metres of a raw value when it lies in [lo, hi] (lo, hi finite): NaN and +-inf fail the
// comparisons, so no separate finiteness test is needed.
template <class Raw>
inline bool depth_in_range(Raw raw, double scale, double lo, double hi, double& z) {
  z = static_cast<double>(raw) * scale;
  return z >= lo && z <= hi;
}

template <bool World, class Raw>
Points3 backproject_typed(const Raw* depth, int H, int W, const Unprojector& unproject,
                          const BackprojectOptions& o) {
  const double scale = o.depth_scale, lo = o.depth_min, hi = o.depth_max;
  const std::size_t n = static_cast<std::size_t>(H) * static_cast<std::size_t>(W);
  Index valid = 0;
  double z = 0.0;
  for (std::size_t i = 0; i < n; ++i) valid += depth_in_range(depth[i], scale, lo, hi, z);
  Points3 out(valid, 3);
  double* dst = out.data();
  for (int v = 0; v < H; ++v) {
    const Raw* row = depth + static_cast<std::size_t>(v) * static_cast<std::size_t>(W);
    const double y = unproject.row_y(v);
    for (int u = 0; u < W; ++u) {
      if (!depth_in_range(row[u], scale, lo, hi, z)) continue;
      unproject.put<World>(u, y, z, dst);
      dst += 3;
    }
  }
  return out;
}

// Pass 3 of backproject_instances: every kept pixel (dense id > 0, depth in range) into its label's
// rows. `cursor[id]` is the next row of id; ids[i] is 0 for pixels that are dropped.
template <bool World, class Raw>
void scatter_instances(const Raw* depth, const std::int32_t* ids, int H, int W, const Unprojector& unproject,
                       const BackprojectOptions& o, double** cursor) {
  const double scale = o.depth_scale, lo = o.depth_min, hi = o.depth_max;
  double z = 0.0;
  for (int v = 0; v < H; ++v) {
    const std::size_t row = static_cast<std::size_t>(v) * static_cast<std::size_t>(W);
    const double y = unproject.row_y(v);
    for (int u = 0; u < W; ++u) {
      const std::int32_t id = ids[row + static_cast<std::size_t>(u)];
      if (id == 0 || !depth_in_range(depth[row + static_cast<std::size_t>(u)], scale, lo, hi, z)) continue;
      unproject.put<World>(u, y, z, cursor[id]);
      cursor[id] += 3;
    }
  }
}

// Counts the kept pixels of every dense id (as scatter_instances keeps them).
template <class Raw>
void count_instances(const Raw* depth, const std::int32_t* ids, std::size_t n, const BackprojectOptions& o,
                     std::vector<Index>& counts) {
  const double scale = o.depth_scale, lo = o.depth_min, hi = o.depth_max;
  double z = 0.0;
  for (std::size_t i = 0; i < n; ++i)
    if (ids[i] != 0 && depth_in_range(depth[i], scale, lo, hi, z)) ++counts[static_cast<std::size_t>(ids[i])];
}

// Calls fn(raw depth pointer, std::bool_constant<world frame>): the one place that turns the depth's
// element type and the frame into template arguments of the per-pixel loops.
template <class Fn>
decltype(auto) with_depth_type_and_frame(const DepthView& depth, const BackprojectOptions& o, Fn&& fn) {
  const bool world = o.T_world_camera.has_value();
  if (depth.f32) return world ? fn(depth.f32, std::true_type{}) : fn(depth.f32, std::false_type{});
  return world ? fn(depth.u16, std::true_type{}) : fn(depth.u16, std::false_type{});
}

}  // namespace

Points3 backproject(const DepthView& depth, const Eigen::Matrix3d& K, const BackprojectOptions& options) {
  check_backproject_inputs(depth, K, options);
  const Unprojector unproject(K, options);
  return with_depth_type_and_frame(depth, options, [&](const auto* raw, auto world) {
    return backproject_typed<decltype(world)::value>(raw, depth.height, depth.width, unproject, options);
  });
}

InstanceClouds backproject_instances(const DepthView& depth, const std::int32_t* labels,
                                     const Eigen::Matrix3d& K, const BackprojectOptions& options,
                                     const std::vector<std::int32_t>& ignore_labels) {
  check_backproject_inputs(depth, K, options);
  if (labels == nullptr) throw std::invalid_argument("labels must be an int32 image of the depth's size");
  const int H = depth.height, W = depth.width;
  const std::size_t n = static_cast<std::size_t>(H) * static_cast<std::size_t>(W);

  // Pass 1: dense ids (0 = background) for the labels present. Labels are spatially coherent, so a
  // one-entry cache in front of the hash map answers almost every pixel.
  std::unordered_map<std::int32_t, std::int32_t> dense_of;
  std::vector<std::int32_t> label_of_dense{-1};
  for (std::int32_t l : ignore_labels) dense_of.emplace(l, 0);
  std::vector<std::int32_t> ids(n);
  std::int32_t last_label = 0, last_dense = -1;
  for (std::size_t i = 0; i < n; ++i) {
    const std::int32_t l = labels[i];
    if (l != last_label || last_dense < 0) {
      last_label = l;
      if (l < 0) {
        last_dense = 0;
      } else {
        auto [it, inserted] = dense_of.emplace(l, static_cast<std::int32_t>(label_of_dense.size()));
        if (inserted) label_of_dense.push_back(l);
        last_dense = it->second;
      }
    }
    ids[i] = last_dense;
  }

  // Pass 2 (optional): a pixel is kept only when the min and max of its window equal its own id;
  // the others get id 0. (OpenCV's morphology takes float images: ids are exact in float32, far
  // fewer than 2^24 instances per image.)
  if (options.erode_pixels > 0) {
    cv::Mat dense(H, W, CV_32F), lo, hi;
    float* dense_px = dense.ptr<float>();
    for (std::size_t i = 0; i < n; ++i) dense_px[i] = static_cast<float>(ids[i]);
    const int k = 2 * options.erode_pixels + 1;
    const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k));
    // Replicated borders: the image edge does not count as another label.
    cv::erode(dense, lo, kernel, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
    cv::dilate(dense, hi, kernel, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
    const float* lo_px = lo.ptr<float>();
    const float* hi_px = hi.ptr<float>();
    for (std::size_t i = 0; i < n; ++i)
      if (lo_px[i] != dense_px[i] || hi_px[i] != dense_px[i]) ids[i] = 0;
  }

  // Counts, then one buffer grouped by label in ascending order, each group in pixel order. The
  // depth is read again in the fill rather than kept per pixel: a second read is cheaper than
  // allocating and touching another image.
  const std::size_t num_ids = label_of_dense.size();
  std::vector<Index> counts(num_ids, 0);
  with_depth_type_and_frame(
      depth, options, [&](const auto* raw, auto) { count_instances(raw, ids.data(), n, options, counts); });
  std::vector<std::size_t> order(num_ids - 1);
  std::iota(order.begin(), order.end(), std::size_t{1});
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return label_of_dense[a] < label_of_dense[b]; });
  InstanceClouds out;
  out.offsets.push_back(0);
  std::vector<Index> start(num_ids, 0);
  for (const std::size_t id : order) {
    if (counts[id] == 0) continue;
    start[id] = out.offsets.back();
    out.labels.push_back(label_of_dense[id]);
    out.offsets.push_back(out.offsets.back() + counts[id]);
  }
  out.points.resize(out.offsets.back(), 3);
  std::vector<double*> cursor(num_ids, nullptr);
  for (std::size_t id = 1; id < num_ids; ++id) cursor[id] = out.points.data() + 3 * start[id];
  const Unprojector unproject(K, options);
  with_depth_type_and_frame(depth, options, [&](const auto* raw, auto world) {
    scatter_instances<decltype(world)::value>(raw, ids.data(), H, W, unproject, options, cursor.data());
  });
  return out;
}

}  // namespace sgbot
