// Geometric (table-top) segmentation: the dominant plane by RANSAC, then what stands on it, clustered on
// the pixel grid.
//
// Frames and units: points and planes are in the camera frame (OpenCV: x right, y down, z forward),
// metres. A plane (normal n, offset d) holds the points p with n . p + d = 0; n is a unit vector and is
// oriented towards a viewpoint (the camera origin for segment_tabletop), so that the signed distance
// n . p + d is a height: positive on the camera's side of the table.
//
// Errors: bad arguments throw std::invalid_argument naming the argument; inputs that hold no answer
// (no valid depth, no plane) throw std::domain_error with a message that says so. Both become
// ValueError in Python.
#pragma once

#include "sgbot/types.hpp"

#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

namespace sgbot {

struct PlaneFitOptions {
  double distance = 0.01;  ///< metres: a point within this of the plane is an inlier (RANSAC and refit)
  int iterations = 200;    ///< RANSAC iterations at most (PCL stops earlier once 99 % sure)
  /// Optional axis: the plane's normal must lie within max_angle_deg of it (either sign), PCL's
  /// SACMODEL_PERPENDICULAR_PLANE ("perpendicular" to the axis is the plane itself).
  std::optional<Eigen::Vector3d> axis;
  double max_angle_deg = 15.0;
  Eigen::Vector3d viewpoint = Eigen::Vector3d::Zero();  ///< the normal points towards it
  std::uint64_t seed = 0;     ///< permutes the candidate order that PCL's fixed-seed sampler draws from
  int refine_iterations = 2;  ///< least-squares refits on the inliers after RANSAC (0: keep RANSAC's plane)
};

struct PlaneFit {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< unit, towards the viewpoint
  double offset = 0.0;                                ///< d in n . p + d = 0, metres
  std::vector<Index> inliers;                         ///< ascending indices with |n . p + d| <= distance
};

/// Throws std::invalid_argument naming the culprit (distance, iterations, axis, max_angle_deg, ...).
void check_plane_options(const PlaneFitOptions& options);

/// RANSAC plane (PCL SACSegmentation, deterministic: PCL's samplers are seeded with a constant and run
/// on one thread; `seed` only reorders the candidates), then `refine_iterations` least-squares refits
/// (the smallest principal axis of the inliers) with the inliers recomputed after each. Throws
/// std::domain_error when fewer than 3 finite points are given or no plane is found.
PlaneFit fit_plane(const PointsView& points, const PlaneFitOptions& options);

/// Options of segment_tabletop. Heights are metres above the plane, colours 0-255 RGB levels.
struct TabletopOptions {
  double depth_min = 0.2;  ///< metres: pixels outside [depth_min, depth_max] (or 0 / NaN) have no depth
  double depth_max = 1.8;
  /// The table plane (a, b, c, d) in the camera frame: skips RANSAC. Normalised and turned towards the
  /// camera; used as given otherwise.
  std::optional<Eigen::Vector4d> plane;
  /// "Up" in the camera frame: the table's normal must lie within max_angle_deg of it.
  std::optional<Eigen::Vector3d> axis;
  double max_angle_deg = 15.0;
  double plane_distance = 0.01;  ///< metres: the table's inlier band (RANSAC, refit, table_mask)
  int plane_iterations = 200;
  int sample_stride = 8;          ///< RANSAC runs on every sample_stride-th pixel of every such row
  double min_table_share = 0.05;  ///< the plane must hold this share of the sampled valid pixels
  /// The object test. A pixel is an object pixel when it is less than max_height above the plane, not
  /// more than plane_distance below it, and
  ///   its height exceeds certain_height, or
  ///   its median-smoothed height (window 2 smooth_pixels + 1) exceeds min_height, or
  ///   (with rgb) its colour differs from the table's median colour by more than colour_distance and
  ///   its smoothed height exceeds colour_min_height.
  /// The smoothed tests find flat things (cutlery, 3-5 mm) under depth noise far above their height.
  double max_height = 0.5;
  double certain_height = 0.012;
  double min_height = 0.0015;
  double colour_min_height = 0.0005;
  double colour_distance = 40.0;  ///< Euclidean RGB distance of a pixel's colour to the table colour
  int smooth_pixels = 2;          ///< median window radius: 0 (none), 1 (3x3) or 2 (5x5)
  /// Clustering: 4-neighbour object pixels join when their 3-D distance is below neighbour_distance
  /// and (with rgb) no channel of their chromaticities c / (R + G + B + 30) differs by edge_chroma or
  /// more (inf: off). Chromaticity ignores shading, so one object's faces stay one cluster.
  double neighbour_distance = 0.02;
  double edge_chroma = 0.06;
  int min_pixels = 50;  ///< smaller clusters are dropped (label -1)
  std::uint64_t seed = 0;
  int num_threads = 1;  ///< per-pixel stages split by rows (0: all hardware threads); same result for any
};

/// An image-sized view of inputs. rgb may be null (no colour cues).
struct TabletopInput {
  const float* depth = nullptr;       ///< (H, W) metres along the optical axis
  const std::uint8_t* rgb = nullptr;  ///< (H, W, 3) or null
  int height = 0;
  int width = 0;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  ///< pinhole, OpenCV pixel centres
};

struct TabletopResult {
  std::vector<std::int32_t> labels;      ///< (H, W): -1 not an object, 0..count-1 by size, largest first
  std::vector<float> heights;            ///< (H, W) metres above the plane, NaN where no depth
  std::vector<std::uint8_t> table_mask;  ///< (H, W) 1 where a non-object pixel lies in the plane band
  Eigen::Vector4d plane = Eigen::Vector4d(0, 0, -1, 0);    ///< (a, b, c, d), unit normal towards the camera
  int count = 0;                                           ///< clusters
  Eigen::Vector3d table_colour = Eigen::Vector3d::Zero();  ///< median RGB of the table (0 without rgb)
  double seconds = 0.0;                                    ///< wall time of the whole call
};

void check_tabletop_options(const TabletopOptions& options);

/// Back-projects, fits (or takes) the table plane, finds the object pixels and clusters them. Throws
/// std::invalid_argument for bad inputs and std::domain_error for "depth: no valid pixels" and "no
/// table plane found". The working images (about 13 MB for 640 x 480) are kept per calling thread
/// between calls: allocating them afresh each frame cost as much kernel time as the segmentation.
TabletopResult segment_tabletop(const TabletopInput& input, const TabletopOptions& options);

/// Organised clustering, the last stage of segment_tabletop, on its own (tests use it against a
/// brute-force search). points: (H * W) x 3 floats, row-major pixels; mask: 1 for pixels to cluster;
/// colour: (H * W) x 3 floats or null. A pixel and its right and lower neighbours join when both are
/// in the mask, closer than neighbour_distance in 3-D and (with colour) no channel differs by
/// edge_colour or more (inf: colour ignored). Clusters below min_pixels get -1; the others 0..count-1,
/// largest first (ties: the cluster whose first pixel in row-major order comes first).
std::vector<std::int32_t> cluster_organised(int height, int width, const float* points,
                                            const std::uint8_t* mask, const float* colour,
                                            double neighbour_distance, double edge_colour, int min_pixels,
                                            int* count);

}  // namespace sgbot
