#include "sgbot/backproject.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <numeric>
#include <cmath>
#include <sstream>
#include <stdexcept>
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
    throw std::invalid_argument(std::string(name) + " must be a 4x4 rigid transform with last row [0, 0, 0, 1]");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0.0)
    throw std::invalid_argument(std::string(name) +
                                " must be a rigid transform: its 3x3 block must be a rotation (orthonormal, det +1)");
}

void check_backproject_inputs(const DepthView& depth, const Eigen::Matrix3d& K, const BackprojectOptions& options) {
  if ((depth.f32 == nullptr) == (depth.u16 == nullptr))
    throw std::invalid_argument("depth must be float32 (metres) or uint16 (units of depth_scale)");
  if (depth.height <= 0 || depth.width <= 0) throw std::invalid_argument("depth must be a non-empty (H, W) image");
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

// Maps a pixel to its camera-frame point; the inverse of K applied to (u, v, 1) times z.
struct Unprojector {
  double fx_inv, fy_inv, cx, cy, skew;
  bool world;
  Eigen::Matrix3d R;
  Eigen::Vector3d t;

  Unprojector(const Eigen::Matrix3d& K, const BackprojectOptions& o)
      : fx_inv(1.0 / K(0, 0)), fy_inv(1.0 / K(1, 1)), cx(K(0, 2)), cy(K(1, 2)), skew(K(0, 1)),
        world(o.T_world_camera.has_value()) {
    if (world) {
      R = o.T_world_camera->topLeftCorner<3, 3>();
      t = o.T_world_camera->topRightCorner<3, 1>();
    }
  }
  void operator()(int u, int v, double z, double* out) const {
    const double y = (v - cy) * fy_inv;
    const double x = (u - cx - skew * y) * fx_inv;
    Eigen::Vector3d p(x * z, y * z, z);
    if (world) p = R * p + t;
    out[0] = p[0];
    out[1] = p[1];
    out[2] = p[2];
  }
};

// Depth in metres for a pixel, or a negative value when it is invalid or out of range.
struct DepthReader {
  const DepthView& d;
  double scale, lo, hi;
  double operator()(std::size_t i) const {
    const double z = d.f32 ? static_cast<double>(d.f32[i]) * scale : static_cast<double>(d.u16[i]) * scale;
    return (std::isfinite(z) && z >= lo && z <= hi) ? z : -1.0;
  }
};

}  // namespace

Points3 backproject(const DepthView& depth, const Eigen::Matrix3d& K, const BackprojectOptions& options) {
  check_backproject_inputs(depth, K, options);
  const Unprojector unproject(K, options);
  const DepthReader read{depth, options.depth_scale, options.depth_min, options.depth_max};
  const std::size_t n = static_cast<std::size_t>(depth.height) * static_cast<std::size_t>(depth.width);
  Index valid = 0;
  for (std::size_t i = 0; i < n; ++i) valid += read(i) >= 0.0;
  Points3 out(valid, 3);
  double* dst = out.data();
  for (int v = 0; v < depth.height; ++v) {
    const std::size_t row = static_cast<std::size_t>(v) * static_cast<std::size_t>(depth.width);
    for (int u = 0; u < depth.width; ++u) {
      const double zi = read(row + static_cast<std::size_t>(u));
      if (zi < 0.0) continue;
      unproject(u, v, zi, dst);
      dst += 3;
    }
  }
  return out;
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
  cv::Mat dense(H, W, CV_32F);
  float* dense_px = dense.ptr<float>();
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
    dense_px[i] = static_cast<float>(last_dense);  // exact: far fewer than 2^24 instances per image
  }

  // Pass 2 (optional): a pixel is interior when the min and max of its window equal its own id.
  cv::Mat lo, hi;
  const bool erode = options.erode_pixels > 0;
  if (erode) {
    const int k = 2 * options.erode_pixels + 1;
    const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k));
    // Replicated borders: the image edge does not count as another label.
    cv::erode(dense, lo, kernel, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
    cv::dilate(dense, hi, kernel, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  }
  const float* lo_px = erode ? lo.ptr<float>() : nullptr;
  const float* hi_px = erode ? hi.ptr<float>() : nullptr;

  // Pass 3: count the kept pixels of every id. Pass 4 reads the depth again rather than keeping a
  // per-pixel copy: a second read is cheaper than allocating and touching another image.
  const DepthReader read{depth, options.depth_scale, options.depth_min, options.depth_max};
  const std::size_t num_ids = label_of_dense.size();
  auto kept_id = [&](std::size_t i) -> std::size_t {  // dense id of a kept pixel, 0 otherwise
    const float id = dense_px[i];
    if (id == 0.0f || (erode && (lo_px[i] != id || hi_px[i] != id))) return 0;
    return static_cast<std::size_t>(id);
  };
  std::vector<Index> counts(num_ids, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t id = kept_id(i);
    if (id != 0 && read(i) >= 0.0) ++counts[id];
  }

  // Pass 4: fill one buffer, grouped by label in ascending order, each group in pixel order.
  std::vector<std::size_t> order(num_ids - 1);
  std::iota(order.begin(), order.end(), std::size_t{1});
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return label_of_dense[a] < label_of_dense[b]; });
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
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(W) + static_cast<std::size_t>(u);
      const std::size_t id = kept_id(i);
      if (id == 0) continue;
      const double zi = read(i);
      if (zi < 0.0) continue;
      unproject(u, v, zi, cursor[id]);
      cursor[id] += 3;
    }
  }
  return out;
}

}  // namespace sgbot
