// The RANSAC plane fit, organised clustering and table-top segmentation against brute-force oracles and
// ray-cast synthetic frames (a camera above a table with boxes; fixed seeds).
#include "sgbot/segment.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <deque>
#include <limits>
#include <random>
#include <stdexcept>

namespace sgbot {
namespace {

constexpr double kPi = 3.14159265358979323846;

double angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::min(1.0, a.normalized().dot(b.normalized()))) * 180.0 / kPi;
}

// Points on the plane n . p + d = 0 with Gaussian noise along n, and uniform outliers in a box.
Points3 noisy_plane(const Eigen::Vector3d& n, double d, int on_plane, int outliers, double sigma,
                    std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  std::normal_distribution<double> g(0.0, sigma);
  const Eigen::Vector3d e1 = n.unitOrthogonal(), e2 = n.cross(e1);
  Points3 p(on_plane + outliers, 3);
  for (int i = 0; i < on_plane; ++i) p.row(i) = (-d * n + u(rng) * e1 + u(rng) * e2 + g(rng) * n).transpose();
  for (int i = on_plane; i < on_plane + outliers; ++i) p.row(i) << u(rng), u(rng), 1.0 + u(rng);
  return p;
}

TEST(FitPlane, NoisyPlaneWithOutliersGivesTheTrueNormalAndTheExactInlierSet) {
  const Eigen::Vector3d n_true = Eigen::Vector3d(0.2, -0.6, -0.75).normalized();
  const double d_true = 0.9;  // the origin (the viewpoint) is on the positive side: n . 0 + d > 0
  const Points3 p = noisy_plane(n_true, d_true, 3000, 1500, 0.002, 7);
  PlaneFitOptions o;
  const PlaneFit fit = fit_plane(PointsView(p.data(), p.rows(), 3), o);
  EXPECT_LT(angle_deg(fit.normal, n_true), 0.2);  // same sign: oriented towards the viewpoint
  EXPECT_NEAR(fit.offset, d_true, 5e-4);
  EXPECT_NEAR(fit.normal.norm(), 1.0, 1e-12);
  // Exhaustive: the inliers are exactly the points within distance of the returned plane, ascending.
  std::vector<Index> expected;
  for (Index i = 0; i < p.rows(); ++i)
    if (std::abs(fit.normal.dot(p.row(i).transpose()) + fit.offset) <= o.distance) expected.push_back(i);
  EXPECT_EQ(fit.inliers, expected);
  // Every on-plane point (noise 5 sigma < distance) is among them.
  EXPECT_EQ(std::count_if(fit.inliers.begin(), fit.inliers.end(), [](Index i) { return i < 3000; }), 3000);
}

TEST(FitPlane, IsDeterministicAndTheSeedOnlyReordersTheSampling) {
  const Points3 p = noisy_plane(Eigen::Vector3d(0, 0, 1), -0.1, 800, 800, 0.003, 11);
  const PointsView view(p.data(), p.rows(), 3);
  PlaneFitOptions o;
  o.refine_iterations = 0;  // RANSAC's own plane: any sampling difference would show
  const PlaneFit a = fit_plane(view, o), b = fit_plane(view, o);
  EXPECT_EQ(a.normal, b.normal);
  EXPECT_EQ(a.offset, b.offset);
  EXPECT_EQ(a.inliers, b.inliers);
  o.seed = 12345;
  const PlaneFit c = fit_plane(view, o);
  EXPECT_LT(angle_deg(c.normal, a.normal), 2.0);  // another sample of the same plane
  EXPECT_NE(c.normal, a.normal);
}

TEST(FitPlane, AxisPicksTheSmallerPlaneWithinTheCone) {
  // A wall (2000 points, normal x) and a table (1000 points, normal z): without a hint RANSAC takes
  // the wall; with "up" as the axis, the table.
  const Points3 wall = noisy_plane(Eigen::Vector3d(1, 0, 0), -0.3, 2000, 0, 0.002, 3);
  const Points3 table = noisy_plane(Eigen::Vector3d(0, 0, 1), 0.2, 1000, 0, 0.002, 4);
  Points3 p(3000, 3);
  p << wall, table;
  const PointsView view(p.data(), p.rows(), 3);
  PlaneFitOptions o;
  o.viewpoint = Eigen::Vector3d(0, 0, 1);
  EXPECT_LT(angle_deg(fit_plane(view, o).normal.cwiseAbs(), Eigen::Vector3d(1, 0, 0)), 1.0);
  o.axis = Eigen::Vector3d(0.05, 0.0, 1.0);
  o.max_angle_deg = 10.0;
  const PlaneFit fit = fit_plane(view, o);
  EXPECT_LT(angle_deg(fit.normal, Eigen::Vector3d(0, 0, 1)), 0.5);  // towards the viewpoint above
  EXPECT_NEAR(fit.offset, 0.2, 1e-3);
}

TEST(FitPlane, NoPlaneIsADomainErrorAndBadOptionsAreInvalid) {
  Points3 two(2, 3);
  two << 0, 0, 1, 1, 0, 1;
  EXPECT_THROW(fit_plane(PointsView(two.data(), 2, 3), PlaneFitOptions{}), std::domain_error);
  Points3 line(50, 3);
  for (int i = 0; i < 50; ++i) line.row(i) << 0.01 * i, 0.02 * i, 1.0;
  EXPECT_THROW(fit_plane(PointsView(line.data(), 50, 3), PlaneFitOptions{}), std::domain_error);
  PlaneFitOptions bad;
  bad.distance = 0.0;
  EXPECT_THROW(fit_plane(PointsView(line.data(), 50, 3), bad), std::invalid_argument);
  bad = PlaneFitOptions{};
  bad.axis = Eigen::Vector3d::Zero();
  EXPECT_THROW(fit_plane(PointsView(line.data(), 50, 3), bad), std::invalid_argument);
}

// ---- organised clustering against breadth-first search --------------------------------------------

std::vector<std::int32_t> bfs_clusters(int H, int W, const std::vector<float>& points,
                                       const std::vector<std::uint8_t>& mask, const float* colour,
                                       double reach, double edge, int min_pixels) {
  const std::size_t n = static_cast<std::size_t>(H) * static_cast<std::size_t>(W);
  auto joins = [&](std::size_t a, std::size_t b) {
    double d2 = 0.0, worst = 0.0;
    for (int c = 0; c < 3; ++c) d2 += std::pow(points[3 * a + c] - points[3 * b + c], 2);
    if (colour)
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, double(std::abs(colour[3 * a + c] - colour[3 * b + c])));
    return mask[a] && mask[b] && d2 < reach * reach && (!colour || worst < edge);
  };
  std::vector<int> component(n, -1);
  std::vector<std::vector<std::size_t>> members;
  for (std::size_t s = 0; s < n; ++s) {
    if (!mask[s] || component[s] >= 0) continue;
    members.emplace_back();
    std::deque<std::size_t> queue{s};
    component[s] = static_cast<int>(members.size() - 1);
    while (!queue.empty()) {
      const std::size_t i = queue.front();
      queue.pop_front();
      members.back().push_back(i);
      const int u = static_cast<int>(i % W), v = static_cast<int>(i / W);
      const int du[4] = {1, -1, 0, 0}, dv[4] = {0, 0, 1, -1};
      for (int k = 0; k < 4; ++k) {
        const int uu = u + du[k], vv = v + dv[k];
        if (uu < 0 || vv < 0 || uu >= W || vv >= H) continue;
        const std::size_t j = static_cast<std::size_t>(vv) * W + static_cast<std::size_t>(uu);
        if (component[j] < 0 && joins(i, j)) {
          component[j] = component[s];
          queue.push_back(j);
        }
      }
    }
  }
  // Largest first, ties by first pixel (= the BFS start, the smallest index of the component).
  std::vector<std::size_t> order;
  for (std::size_t c = 0; c < members.size(); ++c)
    if (static_cast<int>(members[c].size()) >= min_pixels) order.push_back(c);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return members[a].size() > members[b].size(); });
  std::vector<std::int32_t> labels(n, -1);
  for (std::size_t k = 0; k < order.size(); ++k)
    for (std::size_t i : members[order[k]]) labels[i] = static_cast<std::int32_t>(k);
  return labels;
}

TEST(ClusterOrganised, MatchesBreadthFirstSearchOnRandomImages) {
  for (std::uint32_t seed = 0; seed < 12; ++seed) {
    const int H = 23, W = 31;
    const std::size_t n = static_cast<std::size_t>(H * W);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::vector<float> points(3 * n), colour(3 * n);
    std::vector<std::uint8_t> mask(n);
    for (std::size_t i = 0; i < n; ++i) {
      const float x = static_cast<float>(i % W), y = static_cast<float>(i / W);
      points[3 * i] = 0.01f * x;
      points[3 * i + 1] = 0.01f * y;
      points[3 * i + 2] = 1.0f + (u(rng) < 0.15f ? 0.05f : 0.0f) + 0.003f * u(rng);  // depth steps
      for (int c = 0; c < 3; ++c) colour[3 * i + c] = u(rng) < 0.1f ? 200.0f : 100.0f + 5.0f * u(rng);
      mask[i] = u(rng) < 0.75f;
    }
    for (const bool with_colour : {false, true}) {
      const float* c = with_colour ? colour.data() : nullptr;
      int count = -1;
      const auto labels = cluster_organised(H, W, points.data(), mask.data(), c, 0.015, 30.0, 3, &count);
      const auto expected = bfs_clusters(H, W, points, mask, c, 0.015, 30.0, 3);
      EXPECT_EQ(labels, expected) << "seed " << seed << " colour " << with_colour;
      EXPECT_EQ(count, 1 + *std::max_element(expected.begin(), expected.end()));
    }
  }
}

// ---- table-top segmentation on ray-cast frames ------------------------------------------------------

struct Box {
  Eigen::Vector3d lo, hi;  // world, z up, on the table (lo.z = 0)
  Eigen::Vector3d rgb;
};

struct Frame {
  int H = 120, W = 160;
  Eigen::Matrix3d K;
  Eigen::Matrix3d R_world_camera;
  Eigen::Vector3d eye;
  std::vector<float> depth;
  std::vector<std::uint8_t> rgb;
  std::vector<int> truth;  // box index per pixel, -1 table, -2 nothing (no depth)
};

// Slab test: the entry distance of the ray into the box, or inf.
double ray_box(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Box& b) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    const double inv = 1.0 / d[a];
    double ta = (b.lo[a] - o[a]) * inv, tb = (b.hi[a] - o[a]) * inv;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 <= t1 ? t0 : std::numeric_limits<double>::infinity();
}

// A 160x120 camera 0.6 m behind and 0.7 m above the table centre, looking at it; the table is 1.0 x 0.8 m
// at z = 0, nothing beyond it. Depth noise sigma_depth along the optical axis, colour noise 3 levels.
Frame render(const std::vector<Box>& boxes, double sigma_depth, std::uint32_t seed) {
  Frame f;
  f.K << 160.0, 0.0, 79.5, 0.0, 160.0, 59.5, 0.0, 0.0, 1.0;
  f.eye = Eigen::Vector3d(0.0, -0.6, 0.7);
  const Eigen::Vector3d forward = (-f.eye).normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  f.R_world_camera.col(0) = right;
  f.R_world_camera.col(1) = down;
  f.R_world_camera.col(2) = forward;
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  const std::size_t n = static_cast<std::size_t>(f.H * f.W);
  f.depth.assign(n, 0.0f);
  f.rgb.assign(3 * n, 0);
  f.truth.assign(n, -2);
  const Eigen::Vector3d table_rgb(194, 150, 101);
  for (int v = 0; v < f.H; ++v)
    for (int u = 0; u < f.W; ++u) {
      const std::size_t i = static_cast<std::size_t>(v * f.W + u);
      const Eigen::Vector3d ray_cam((u - f.K(0, 2)) / f.K(0, 0), (v - f.K(1, 2)) / f.K(1, 1), 1.0);
      const Eigen::Vector3d ray = f.R_world_camera * ray_cam;
      double best = std::numeric_limits<double>::infinity();
      Eigen::Vector3d colour = table_rgb;
      const double t_table = -f.eye.z() / ray.z();
      const Eigen::Vector3d hit = f.eye + t_table * ray;
      if (t_table > 0 && std::abs(hit.x()) < 0.5 && std::abs(hit.y()) < 0.4) {
        best = t_table;
        f.truth[i] = -1;
      }
      for (std::size_t b = 0; b < boxes.size(); ++b) {
        const double t = ray_box(f.eye, ray, boxes[b]);
        if (t < best) {
          best = t;
          f.truth[i] = static_cast<int>(b);
          colour = boxes[b].rgb;
        }
      }
      if (!std::isfinite(best)) continue;
      f.depth[i] = static_cast<float>(best * ray_cam.z() + sigma_depth * g(rng));  // ray_cam.z = 1
      for (int c = 0; c < 3; ++c)
        f.rgb[3 * i + c] = static_cast<std::uint8_t>(std::clamp(colour[c] + 3.0 * g(rng), 0.0, 255.0));
    }
  return f;
}

TabletopResult segment(const Frame& f, const TabletopOptions& o, bool with_rgb = true) {
  TabletopInput in;
  in.depth = f.depth.data();
  in.rgb = with_rgb ? f.rgb.data() : nullptr;
  in.height = f.H;
  in.width = f.W;
  in.K = f.K;
  return segment_tabletop(in, o);
}

// IoU of cluster `label` with box `box`'s pixels.
double iou(const TabletopResult& r, const Frame& f, int label, int box) {
  int both = 0, either = 0;
  for (std::size_t i = 0; i < r.labels.size(); ++i) {
    const bool a = r.labels[i] == label, b = f.truth[i] == box;
    both += a && b;
    either += a || b;
  }
  return either ? static_cast<double>(both) / either : 0.0;
}

// The best IoU of any cluster with box `box`.
double best_iou(const TabletopResult& r, const Frame& f, int box) {
  double best = 0.0;
  for (int k = 0; k < r.count; ++k) best = std::max(best, iou(r, f, k, box));
  return best;
}

TabletopOptions small_image_options() {
  TabletopOptions o;
  o.sample_stride = 2;
  o.min_pixels = 25;  // 160 x 120 pixels: a 16th of a 640 x 480 frame's
  return o;
}

TEST(SegmentTabletop, TwoSeparateBoxesAndTheTablePlane) {
  const std::vector<Box> boxes = {{{-0.25, -0.05, 0}, {-0.1, 0.1, 0.08}, {40, 160, 60}},
                                  {{0.1, 0.0, 0}, {0.2, 0.1, 0.12}, {200, 200, 210}}};
  const Frame f = render(boxes, 0.002, 1);
  const TabletopResult r = segment(f, small_image_options());
  ASSERT_EQ(r.count, 2);
  EXPECT_GT(best_iou(r, f, 0), 0.85);
  EXPECT_GT(best_iou(r, f, 1), 0.85);
  // The plane: world z = 0 seen from the camera, normal up (towards the camera), offset the eye height.
  const Eigen::Vector3d up_in_camera = f.R_world_camera.transpose() * Eigen::Vector3d::UnitZ();
  EXPECT_LT(angle_deg(r.plane.head<3>(), up_in_camera), 0.5);
  EXPECT_NEAR(r.plane[3], 0.7, 0.003);
  // Heights: a box top pixel is at its height, NaN where there is no depth; the table mask is the table.
  int table_right = 0, table_pixels = 0;
  for (std::size_t i = 0; i < r.labels.size(); ++i) {
    if (f.truth[i] == -2) {
      EXPECT_TRUE(std::isnan(r.heights[i]));
    }
    if (f.truth[i] == -1) {
      ++table_pixels;
      table_right += r.table_mask[i];
    }
    if (r.table_mask[i]) {
      EXPECT_LT(r.labels[i], 0);
    }
  }
  EXPECT_GT(table_right, 0.98 * table_pixels);
}

TEST(SegmentTabletop, TouchingBoxesOfDifferentColoursSplitOnTheColourEdge) {
  // Two boxes of one height sharing a face: one surface in 3-D, two hues.
  const std::vector<Box> boxes = {{{-0.15, -0.05, 0}, {0.0, 0.1, 0.06}, {200, 40, 40}},
                                  {{0.0, -0.05, 0}, {0.15, 0.1, 0.06}, {40, 60, 200}}};
  const Frame f = render(boxes, 0.002, 2);
  TabletopOptions o = small_image_options();
  const TabletopResult split = segment(f, o);
  ASSERT_EQ(split.count, 2);
  EXPECT_GT(best_iou(split, f, 0), 0.8);
  EXPECT_GT(best_iou(split, f, 1), 0.8);
  o.edge_chroma = std::numeric_limits<double>::infinity();
  EXPECT_EQ(segment(f, o).count, 1);  // geometry alone joins them
  EXPECT_EQ(segment(f, small_image_options(), /*with_rgb=*/false).count, 1);
}

TEST(SegmentTabletop, FlatObjectOf4mmSurvivesUnder3mmNoise) {
  // A knife-like slab 20 cm x 3 cm x 4 mm: geometry alone must find it (no rgb), and with colour too.
  const std::vector<Box> boxes = {{{-0.1, -0.02, 0}, {0.1, 0.01, 0.004}, {190, 190, 195}}};
  const Frame f = render(boxes, 0.003, 3);
  for (const bool with_rgb : {false, true}) {
    const TabletopResult r = segment(f, small_image_options(), with_rgb);
    ASSERT_GE(r.count, 1) << "rgb " << with_rgb;
    EXPECT_EQ(r.count, 1) << "no false clusters, rgb " << with_rgb;
    EXPECT_GT(iou(r, f, 0, 0), 0.5) << "rgb " << with_rgb;
  }
  // A per-pixel threshold (no smoothing, no colour) loses it above the noise (3 mm and up) and does
  // worse than the median at the threshold the median uses, where table noise joins the slab.
  const double smoothed = best_iou(segment(f, small_image_options(), false), f, 0);
  TabletopOptions per_pixel = small_image_options();
  per_pixel.smooth_pixels = 0;
  for (const double threshold : {0.003, 0.005, 0.008}) {
    per_pixel.min_height = threshold;
    EXPECT_LT(best_iou(segment(f, per_pixel, false), f, 0), 0.5) << threshold;
  }
  per_pixel.min_height = small_image_options().min_height;
  EXPECT_LT(best_iou(segment(f, per_pixel, false), f, 0), smoothed);
}

TEST(SegmentTabletop, EmptyTableGivesNoClusters) {
  const Frame f = render({}, 0.003, 4);
  const TabletopResult r = segment(f, small_image_options());
  EXPECT_EQ(r.count, 0);
  EXPECT_TRUE(std::all_of(r.labels.begin(), r.labels.end(), [](std::int32_t l) { return l == -1; }));
  EXPECT_NEAR(r.table_colour[0], 194, 2);
}

TEST(SegmentTabletop, InvalidPixelsAreSkippedAndAllInvalidIsAnError) {
  const std::vector<Box> boxes = {{{-0.05, -0.05, 0}, {0.05, 0.05, 0.1}, {40, 160, 60}}};
  Frame f = render(boxes, 0.002, 5);
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (std::size_t i = 0; i < f.depth.size(); ++i) {
    const double x = u(rng);
    if (x < 0.05) f.depth[i] = 0.0f;
    if (x > 0.95) f.depth[i] = std::numeric_limits<float>::quiet_NaN();
    if (x > 0.05 && x < 0.06) f.depth[i] = 7.0f;  // out of range
  }
  const TabletopResult r = segment(f, small_image_options());
  ASSERT_EQ(r.count, 1);
  EXPECT_GT(best_iou(r, f, 0), 0.8);
  for (std::size_t i = 0; i < f.depth.size(); ++i)
    if (!(f.depth[i] > 0.2f && f.depth[i] < 1.8f)) {
      EXPECT_TRUE(std::isnan(r.heights[i]));
      EXPECT_EQ(r.labels[i], -1);
      EXPECT_EQ(r.table_mask[i], 0);
    }
  std::fill(f.depth.begin(), f.depth.end(), 0.0f);
  try {
    segment(f, small_image_options());
    FAIL() << "expected a domain_error";
  } catch (const std::domain_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("depth: no valid pixels", 0), 0u) << e.what();
  }
}

TEST(SegmentTabletop, GivenPlaneSkipsTheFitAndAxisRestrictsIt) {
  const Frame f = render({{{-0.05, -0.05, 0}, {0.05, 0.05, 0.1}, {40, 160, 60}}}, 0.002, 6);
  const Eigen::Vector3d up = f.R_world_camera.transpose() * Eigen::Vector3d::UnitZ();
  TabletopOptions o = small_image_options();
  o.plane = Eigen::Vector4d(-up.x(), -up.y(), -up.z(), -0.7);  // the wrong sign: turned towards the camera
  const TabletopResult given = segment(f, o);
  EXPECT_LT(angle_deg(given.plane.head<3>(), up), 1e-9);
  EXPECT_NEAR(given.plane[3], 0.7, 1e-12);
  EXPECT_EQ(given.count, 1);
  // An axis far from the table's normal: no plane in the cone.
  o.plane.reset();
  o.axis = Eigen::Vector3d(1.0, 0.0, 0.0);
  o.max_angle_deg = 10.0;
  EXPECT_THROW(segment(f, o), std::domain_error);
  o.axis = up + Eigen::Vector3d(0.05, 0.0, 0.0);
  EXPECT_LT(angle_deg(segment(f, o).plane.head<3>(), up), 0.5);
}

TEST(SegmentTabletop, SameResultOnAnyThreadCount) {
  const Frame f = render({{{-0.2, -0.1, 0}, {-0.1, 0.0, 0.05}, {40, 160, 60}},
                          {{0.0, 0.0, 0}, {0.15, 0.03, 0.004}, {220, 220, 220}}},
                         0.003, 7);
  TabletopOptions o = small_image_options();
  const TabletopResult one = segment(f, o);
  for (const int threads : {2, 3}) {
    o.num_threads = threads;
    const TabletopResult many = segment(f, o);
    EXPECT_EQ(many.labels, one.labels);
    EXPECT_EQ(many.plane, one.plane);
    EXPECT_EQ(std::memcmp(many.heights.data(), one.heights.data(), 4 * one.heights.size()), 0);
  }
}

TEST(SegmentTabletop, BadOptionsNameTheArgument) {
  const Frame f = render({}, 0.002, 8);
  TabletopOptions o;
  o.smooth_pixels = 3;
  EXPECT_THROW(segment(f, o), std::invalid_argument);
  o = TabletopOptions{};
  o.plane_distance = -1.0;
  try {
    segment(f, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("plane_distance", 0), 0u) << e.what();
  }
}

}  // namespace
}  // namespace sgbot
