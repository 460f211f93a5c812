// Multi-seed point-to-point ICP: align an observed (often partial) cloud P onto a target cloud Q.
//
// The result T = T_goal_initial maps P onto Q: q ~= R p + t. Both clouds are centred on their centroids,
// every seed rotation R0 is tried as T0 = [R0 | mean(Q) - R0 mean(P)], and each is refined by ICP with
// a maximum correspondence distance. The score of a candidate is the truncated mean squared
// closest-point distance, mean_i min(d_i^2, d_max^2): it rewards low residuals and many inliers at once
// (a low inlier RMSE alone favours solutions that explain few points).
//
// Speed comes from three things that keep the search exact:
//  * seeds are deduplicated (the paper's closed 5x5x5 Euler grid holds only 24 distinct rotations);
//  * nearest neighbours come from a bucket grid over Q, bounded by the distance to the previous
//    iteration's correspondence, so a converging query touches a few cells;
//  * coarse-to-fine: every seed runs `coarse_iterations` on `coarse_points` farthest-point samples of
//    P with approximate neighbours (a lazily filled nearest-to-cell-centre grid) and a wider pairing
//    distance, then the best `refine_top` seeds run on all of P: approximate neighbours until they
//    settle, exact ones until convergence.
//
// Convergence: an update below the translation and rotation tolerances, correspondences that repeat,
// or a truncated score that improves by less than relative_score_tolerance (ICP slides along a
// symmetry forever without gaining anything).
#pragma once

#include "sgbot/types.hpp"

#include <vector>

namespace sgbot {

/// Rotations R = Rz(c) Ry(b) Rx(a) for every (a, b, c) of `values` x `values` x `values`.
std::vector<Eigen::Matrix3d> euler_grid_rotations(const std::vector<double>& values);

/// Rotations about the world z axis by 2 pi k / count, k = 0..count-1; with `flip` the same again
/// preceded by a half turn about x (cutlery lying upside down).
std::vector<Eigen::Matrix3d> yaw_rotations(int count, bool flip);

/// Indices of the first occurrence of each distinct rotation (Frobenius distance > tol).
std::vector<int> distinct_rotations(const std::vector<Eigen::Matrix3d>& rotations, double tol = 1e-6);

struct MatchOptions {
  double max_correspondence_distance = 0.02;  ///< metres (the authors' value)
  int max_iterations = 100;                   ///< cap per seed in the refinement stage
  double translation_tolerance = 1e-6;        ///< metres: stop when an update moves less ...
  double rotation_tolerance = 1e-6;           ///< ... and turns less than this (radians),
  double relative_score_tolerance = 1e-3;  ///< or when the truncated score improves by less than this share
  int coarse_points = 100;                 ///< P samples in the coarse stage; <= 0 or >= N uses all of P
  int coarse_iterations = 30;  ///< iterations per seed in the coarse stage; 0 skips the coarse stage
  /// The coarse stage pairs points up to this many times max_correspondence_distance: a partial view's
  /// centroid sits centimetres off the object's, and a wider pairing lets seeds pull that offset in.
  double coarse_distance_factor = 3.0;
  int refine_top = 3;   ///< seeds refined to convergence (all seeds when <= 0)
  int num_threads = 1;  ///< 0: all hardware threads
  /// Seeds start with P's centroid moved onto Q's. When false they rotate P about its own centroid
  /// and leave it in place, which refines a pose that is already close (e.g. a previous estimate).
  bool align_centroids = true;
};

struct MatchResult {
  Transform T = Transform::Identity();  ///< T_goal_initial: maps P onto Q
  double score = 0.0;                   ///< mean_i min(d_i^2, d_max^2) over all of P, m^2
  double residual = 0.0;                ///< mean squared closest-point distance over inliers, m^2
  double inlier_fraction = 0.0;         ///< share of P with a Q point within max_correspondence_distance
  int seed_index = -1;                  ///< index of the winning seed in the seed list given
  int iterations = 0;                   ///< ICP iterations of the winner (coarse + refinement)
  bool converged = false;               ///< the winner met the tolerances before max_iterations
  int seeds_tried = 0;                  ///< distinct seeds evaluated
};

/// Aligns P onto Q. `seeds` are rotations (3x3); duplicates are skipped, indices refer to `seeds`.
/// Throws std::invalid_argument on empty/non-finite clouds, no seeds, or bad options.
MatchResult match(const PointsView& P, const PointsView& Q, const std::vector<Eigen::Matrix3d>& seeds,
                  const MatchOptions& options);

/// match() for several (P_i, Q_i) pairs; parallel over pairs, each pair single-threaded, results in
/// input order and identical to calling match() one pair at a time.
std::vector<MatchResult> match_batch(const std::vector<PointsView>& Ps, const std::vector<PointsView>& Qs,
                                     const std::vector<Eigen::Matrix3d>& seeds, const MatchOptions& options);

/// Validates options; throws std::invalid_argument naming the field.
void check_match_options(const MatchOptions& options);

}  // namespace sgbot
