// Table-top segmentation of one RGB-D frame: back-projection, the table plane, heights, the object test
// and organised clustering (see sgbot/segment.hpp for the rules).
#include "segment_internal.hpp"
#include "sgbot/parallel.hpp"
#include "sgbot/segment.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace sgbot {

namespace {

constexpr double kDegree = 3.14159265358979323846 / 180.0;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Reductions (plane moments, colour histograms) sum over bands of this many rows, in band order, so
// that their floating-point result does not depend on the thread count.
constexpr int kReductionRows = 32;

std::string str(double value) {
  std::string s = std::to_string(value);
  s.erase(s.find_last_not_of('0') + 1);
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s;
}

// Calls fn(first_row, end_row) over bands of `rows` rows covering [0, height), on up to num_threads
// threads. Stages whose per-pixel result depends only on a pixel's neighbourhood give the same image for
// any band size.
template <class Fn>
void for_row_bands(int height, int rows, int num_threads, Fn&& fn) {
  const std::size_t bands = static_cast<std::size_t>((height + rows - 1) / rows);
  parallel_for(bands, num_threads, [&](std::size_t b) {
    const int first = static_cast<int>(b) * rows;
    fn(first, std::min(height, first + rows));
  });
}

// Rows per band for neighbourhood stages: one band on one thread, else about four bands per thread.
int band_rows(int height, int num_threads) {
  const int workers = resolve_threads(num_threads);
  if (workers <= 1) return std::max(height, 1);
  return std::max(16, (height + 4 * workers - 1) / (4 * workers));
}

// Applies an OpenCV neighbourhood filter (window radius `pad`) to rows [first, end) of `src` into `dst`.
// The band is read with `pad` rows either side and the image's own border mirrored (BORDER_REFLECT_101,
// so an edge pixel is not counted several times in its window as OpenCV's replicated median border
// would), which makes a band's result equal the whole image's.
template <class Filter>
void filter_rows(const cv::Mat& src, cv::Mat& dst, int first, int end, int pad, Filter&& filter) {
  const int top = std::max(0, first - pad), bottom = std::min(src.rows, end + pad);
  thread_local cv::Mat padded, out;  // kept between calls, as the Scratch images are
  cv::copyMakeBorder(src.rowRange(top, bottom), padded, pad - (first - top), pad - (bottom - end), pad, pad,
                     cv::BORDER_REFLECT_101 | cv::BORDER_ISOLATED);
  filter(padded, out);
  out(cv::Rect(pad, pad, src.cols, end - first)).copyTo(dst.rowRange(first, end));
}

void check_input(const TabletopInput& in) {
  if (in.depth == nullptr) throw std::invalid_argument("depth is required");
  if (in.height <= 0 || in.width <= 0) throw std::invalid_argument("depth must be a non-empty (H, W) image");
  const Eigen::Matrix3d& K = in.K;
  if (!K.allFinite()) throw std::invalid_argument("K must be finite");
  if (!(K(0, 0) > 0.0) || !(K(1, 1) > 0.0))
    throw std::invalid_argument("K must have positive focal lengths K[0,0] (fx) and K[1,1] (fy)");
  if (K(1, 0) != 0.0 || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) != 1.0)
    throw std::invalid_argument("K must be a pinhole matrix: upper triangular with K[2] = [0, 0, 1]");
}

// Per-pixel working images. One set per calling thread is kept between calls (about 13 MB for a 640 x 480
// frame): allocated afresh, their pages cost the kernel as much time as the segmentation itself.
struct Scratch {
  std::vector<float> xyz;                  // 3 per pixel, NaN where no depth
  std::vector<std::uint8_t> valid;         // 1 where the depth is in range
  std::vector<std::uint8_t> object;        // 1 for object pixels
  std::vector<float> chroma;               // 3 per pixel, for the colour edges
  std::vector<std::int32_t> parent, size;  // the clustering's
  cv::Mat filled, smoothed;                // heights with 0 for no depth, and their median
};

Scratch& scratch() {
  thread_local Scratch s;
  return s;
}

void backproject_pixels(const TabletopInput& in, const TabletopOptions& o, Scratch& cloud) {
  const int H = in.height, W = in.width;
  const std::size_t n = static_cast<std::size_t>(H) * static_cast<std::size_t>(W);
  cloud.xyz.resize(3 * n);
  cloud.valid.resize(n);
  const double fx_inv = 1.0 / in.K(0, 0), fy_inv = 1.0 / in.K(1, 1);
  const double cx = in.K(0, 2), cy = in.K(1, 2), skew = in.K(0, 1);
  const float lo = static_cast<float>(o.depth_min), hi = static_cast<float>(o.depth_max);
  for_row_bands(H, band_rows(H, o.num_threads), o.num_threads, [&](int first, int end) {
    for (int v = first; v < end; ++v) {
      const double y = (v - cy) * fy_inv;
      const std::size_t row = static_cast<std::size_t>(v) * static_cast<std::size_t>(W);
      for (int u = 0; u < W; ++u) {
        const std::size_t i = row + static_cast<std::size_t>(u);
        const float z = in.depth[i];
        float* p = &cloud.xyz[3 * i];
        if (!(z >= lo && z <= hi)) {  // NaN fails too
          p[0] = p[1] = p[2] = kNaN;
          cloud.valid[i] = 0;
          continue;
        }
        const double x = (u - cx - skew * y) * fx_inv;
        p[0] = static_cast<float>(x * z);
        p[1] = static_cast<float>(y * z);
        p[2] = z;
        cloud.valid[i] = 1;
      }
    }
  });
}

// Least-squares refit of `plane` on every valid pixel within `distance` of it.
std::optional<Eigen::Vector4d> refit_on_pixels(const Scratch& cloud, int H, int W,
                                               const Eigen::Vector4d& plane, double distance,
                                               int num_threads) {
  const std::size_t bands = static_cast<std::size_t>((H + kReductionRows - 1) / kReductionRows);
  std::vector<detail::PlaneMoments> per_band(bands);
  for_row_bands(H, kReductionRows, num_threads, [&](int first, int end) {
    detail::PlaneMoments& m = per_band[static_cast<std::size_t>(first / kReductionRows)];
    for (std::size_t i = static_cast<std::size_t>(first) * W; i < static_cast<std::size_t>(end) * W; ++i) {
      if (!cloud.valid[i]) continue;
      const float* p = &cloud.xyz[3 * i];
      if (std::abs(plane[0] * p[0] + plane[1] * p[1] + plane[2] * p[2] + plane[3]) <= distance)
        m.add(p[0], p[1], p[2]);
    }
  });
  detail::PlaneMoments all;
  for (const auto& m : per_band) all.merge(m);
  return all.plane();
}

// The table plane, (a, b, c, d) with a unit normal towards the camera (d >= 0).
Eigen::Vector4d table_plane(const TabletopInput& in, const Scratch& cloud, const TabletopOptions& o) {
  if (o.plane) {
    Eigen::Vector4d plane = *o.plane / o.plane->head<3>().norm();
    return plane[3] < 0.0 ? Eigen::Vector4d(-plane) : plane;
  }
  const int H = in.height, W = in.width, s = o.sample_stride;
  Points3 sample(static_cast<Index>((H / s + 1) * (W / s + 1)), 3);
  Index count = 0;
  for (int v = s / 2; v < H; v += s)
    for (int u = s / 2; u < W; u += s) {
      const std::size_t i = static_cast<std::size_t>(v) * W + static_cast<std::size_t>(u);
      if (!cloud.valid[i]) continue;
      sample.row(count++) << cloud.xyz[3 * i], cloud.xyz[3 * i + 1], cloud.xyz[3 * i + 2];
    }
  if (count < 3)
    throw std::domain_error(
        "no table plane found: fewer than 3 pixels with valid depth on the sampling grid "
        "(sample_stride " +
        std::to_string(s) + ")");
  PlaneFitOptions po;
  po.distance = o.plane_distance;
  po.iterations = o.plane_iterations;
  po.axis = o.axis;
  po.max_angle_deg = o.max_angle_deg;
  po.seed = o.seed;
  po.refine_iterations = 1;
  PlaneFit fit;
  try {
    fit = fit_plane(PointsView(sample.data(), count, 3), po);
  } catch (const std::domain_error& e) {
    throw std::domain_error(std::string("no table plane found: ") + e.what());
  }
  const double share = static_cast<double>(fit.inliers.size()) / static_cast<double>(count);
  if (share < o.min_table_share)
    throw std::domain_error("no table plane found: the best plane" +
                            std::string(o.axis ? " within max_angle_deg of axis" : "") + " holds " +
                            str(100.0 * share) + " % of the sampled depth pixels, below min_table_share " +
                            str(o.min_table_share));
  Eigen::Vector4d plane(fit.normal.x(), fit.normal.y(), fit.normal.z(), fit.offset);
  const std::optional<Eigen::Vector4d> refit =
      refit_on_pixels(cloud, H, W, plane, o.plane_distance, o.num_threads);
  if (refit && !(o.axis && detail::normal_axis_angle_deg(refit->head<3>(), *o.axis) > o.max_angle_deg))
    plane = *refit;
  return plane[3] < 0.0 ? Eigen::Vector4d(-plane) : plane;
}

// Per-channel median colour of the table pixels (in the plane band, smoothed height below min_height:
// not cutlery), from 256-bin histograms.
Eigen::Vector3d table_colour(const cv::Mat& rgb, const std::vector<float>& heights, const cv::Mat& smoothed,
                             const TabletopOptions& o) {
  const int H = rgb.rows, W = rgb.cols;
  const std::size_t bands = static_cast<std::size_t>((H + kReductionRows - 1) / kReductionRows);
  std::vector<std::array<std::int64_t, 768>> per_band(bands);
  for_row_bands(H, kReductionRows, o.num_threads, [&](int first, int end) {
    auto& histogram = per_band[static_cast<std::size_t>(first / kReductionRows)];
    histogram.fill(0);
    for (int v = first; v < end; ++v) {
      const std::uint8_t* c = rgb.ptr<std::uint8_t>(v);
      const float* hs = smoothed.ptr<float>(v);
      for (int u = 0; u < W; ++u) {
        const float h = heights[static_cast<std::size_t>(v) * W + static_cast<std::size_t>(u)];
        if (!(std::abs(h) <= o.plane_distance) || !(hs[u] < o.min_height)) continue;
        for (int ch = 0; ch < 3; ++ch) ++histogram[static_cast<std::size_t>(256 * ch + c[3 * u + ch])];
      }
    }
  });
  Eigen::Vector3d median = Eigen::Vector3d::Zero();
  for (int ch = 0; ch < 3; ++ch) {
    std::int64_t total = 0;
    for (const auto& h : per_band)
      for (int b = 0; b < 256; ++b) total += h[static_cast<std::size_t>(256 * ch + b)];
    std::int64_t seen = 0;
    for (int b = 0; b < 256 && total > 0; ++b) {
      for (const auto& h : per_band) seen += h[static_cast<std::size_t>(256 * ch + b)];
      if (2 * seen >= total) {
        median[ch] = b;
        break;
      }
    }
  }
  return median;
}

// Chromaticity of the raw colour, c / (R + G + B + kChromaOffset) per channel: shading scales all three
// channels alike and leaves it unchanged, so the faces of one box do not read as an edge, while two
// touching objects of different hues do. (Raw colour, not a local mean: a mean would spread a step
// over three pixel pairs.) The offset keeps the sensor noise of dark pixels from reading as an edge.
constexpr float kChromaOffset = 30.0f;

void chromaticity(const std::uint8_t* rgb, std::size_t n, std::vector<float>& chroma) {
  chroma.resize(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* c = rgb + 3 * i;
    const float scale = 1.0f / (static_cast<float>(c[0] + c[1] + c[2]) + kChromaOffset);
    for (int ch = 0; ch < 3; ++ch) chroma[3 * i + static_cast<std::size_t>(ch)] = c[ch] * scale;
  }
}

}  // namespace

void check_tabletop_options(const TabletopOptions& o) {
  if (!std::isfinite(o.depth_min) || !std::isfinite(o.depth_max) || o.depth_min < 0.0 ||
      o.depth_max <= o.depth_min)
    throw std::invalid_argument("depth_range must be finite with 0 <= min < max (metres)");
  if (o.plane) {
    if (!o.plane->allFinite() || !(o.plane->head<3>().norm() > 0.0))
      throw std::invalid_argument("plane must be a finite (a, b, c, d) with a non-zero normal (a, b, c)");
    if (o.axis) throw std::invalid_argument("plane and axis are exclusive: a given plane skips the fit");
  }
  PlaneFitOptions po;
  po.distance = o.plane_distance;
  po.iterations = o.plane_iterations;
  po.axis = o.axis;
  po.max_angle_deg = o.max_angle_deg;
  try {
    check_plane_options(po);
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    // The table-top names of the plane fit's options.
    if (what.rfind("distance", 0) == 0) throw std::invalid_argument("plane_" + what);
    if (what.rfind("iterations", 0) == 0) throw std::invalid_argument("plane_" + what);
    throw;
  }
  if (o.sample_stride < 1 || o.sample_stride > 64)
    throw std::invalid_argument("sample_stride must be in [1, 64]");
  if (!(o.min_table_share >= 0.0 && o.min_table_share <= 1.0))
    throw std::invalid_argument("min_table_share must be in [0, 1]");
  auto positive = [](double value, const char* name) {
    if (!(value > 0.0) || !std::isfinite(value))
      throw std::invalid_argument(std::string(name) + " must be a positive finite number, got " + str(value));
  };
  positive(o.max_height, "max_height");
  positive(o.certain_height, "certain_height");
  positive(o.min_height, "min_height");
  positive(o.colour_min_height, "colour_min_height");
  positive(o.neighbour_distance, "neighbour_distance");
  if (!(o.colour_distance > 0.0))
    throw std::invalid_argument("colour_distance must be > 0 (inf: no colour cue)");
  if (!(o.edge_chroma > 0.0)) throw std::invalid_argument("edge_chroma must be > 0 (inf: no colour edges)");
  if (o.smooth_pixels < 0 || o.smooth_pixels > 2)
    throw std::invalid_argument("smooth_pixels must be 0, 1 (3x3 median) or 2 (5x5 median)");
  if (o.min_pixels < 1) throw std::invalid_argument("min_pixels must be >= 1");
  if (o.num_threads < 0) throw std::invalid_argument("num_threads must be >= 0 (0: all hardware threads)");
}

TabletopResult segment_tabletop(const TabletopInput& in, const TabletopOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  check_input(in);
  check_tabletop_options(o);
  const int H = in.height, W = in.width;
  const std::size_t n = static_cast<std::size_t>(H) * static_cast<std::size_t>(W);
  const int rows = band_rows(H, o.num_threads);

  Scratch& work = scratch();
  backproject_pixels(in, o, work);
  if (std::none_of(work.valid.begin(), work.valid.end(), [](std::uint8_t v) { return v != 0; }))
    throw std::domain_error("depth: no valid pixels (every pixel is 0, NaN or outside depth_range [" +
                            str(o.depth_min) + ", " + str(o.depth_max) + "] m)");
  TabletopResult result;
  result.plane = table_plane(in, work, o);
  const Eigen::Vector4f plane = result.plane.cast<float>();

  // Heights, and a copy with 0 where there is no depth for the median (a hole reads as table).
  result.heights.resize(n);
  work.filled.create(H, W, CV_32F);
  work.smoothed.create(H, W, CV_32F);
  cv::Mat &filled = work.filled, &smoothed = work.smoothed;
  for_row_bands(H, rows, o.num_threads, [&](int first, int end) {
    for (std::size_t i = static_cast<std::size_t>(first) * W; i < static_cast<std::size_t>(end) * W; ++i) {
      const float* p = &work.xyz[3 * i];
      const float h = work.valid[i] ? plane[0] * p[0] + plane[1] * p[1] + plane[2] * p[2] + plane[3] : kNaN;
      result.heights[i] = h;
      filled.ptr<float>()[i] = work.valid[i] ? h : 0.0f;
    }
  });
  const int k = 2 * o.smooth_pixels + 1;
  for_row_bands(H, rows, o.num_threads, [&](int first, int end) {
    if (k == 1) {
      filled.rowRange(first, end).copyTo(smoothed.rowRange(first, end));
      return;
    }
    filter_rows(filled, smoothed, first, end, o.smooth_pixels,
                [k](const cv::Mat& src, cv::Mat& dst) { cv::medianBlur(src, dst, k); });
  });

  // Colour: each pixel's own colour against the table's median. (Not a local mean: it would dilute a
  // fork's thin tines and tint the table pixels around every object.)
  const bool colour = in.rgb != nullptr;
  const cv::Mat rgb = colour ? cv::Mat(H, W, CV_8UC3, const_cast<std::uint8_t*>(in.rgb)) : cv::Mat();
  if (colour) result.table_colour = table_colour(rgb, result.heights, smoothed, o);

  // The object test.
  std::vector<std::uint8_t>& object = work.object;
  object.assign(n, 0);
  const float max_h = static_cast<float>(o.max_height), below = static_cast<float>(-o.plane_distance);
  const float certain = static_cast<float>(o.certain_height), min_h = static_cast<float>(o.min_height);
  const float colour_min_h = static_cast<float>(o.colour_min_height);
  const float colour_d2 = static_cast<float>(o.colour_distance * o.colour_distance);
  const Eigen::Vector3f table_rgb = result.table_colour.cast<float>();
  for_row_bands(H, rows, o.num_threads, [&](int first, int end) {
    for (std::size_t i = static_cast<std::size_t>(first) * W; i < static_cast<std::size_t>(end) * W; ++i) {
      const float h = result.heights[i];
      if (!(h < max_h && h >= below)) continue;  // NaN (no depth) fails
      const float hs = smoothed.ptr<float>()[i];
      bool is_object = h > certain || hs > min_h;
      if (!is_object && colour && hs > colour_min_h) {
        const std::uint8_t* c = in.rgb + 3 * i;
        const float dr = c[0] - table_rgb[0], dg = c[1] - table_rgb[1], db = c[2] - table_rgb[2];
        is_object = dr * dr + dg * dg + db * db > colour_d2;
      }
      object[i] = is_object ? 1 : 0;
    }
  });

  const bool edges = colour && std::isfinite(o.edge_chroma);
  if (edges) chromaticity(in.rgb, n, work.chroma);
  result.count = detail::cluster_organised_into(
      H, W, work.xyz.data(), object.data(), edges ? work.chroma.data() : nullptr, o.neighbour_distance,
      o.edge_chroma, o.min_pixels, work.parent, work.size, result.labels);

  result.table_mask.resize(n);
  const float band = static_cast<float>(o.plane_distance);
  for (std::size_t i = 0; i < n; ++i)
    result.table_mask[i] = (std::abs(result.heights[i]) <= band && result.labels[i] < 0) ? 1 : 0;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace sgbot
