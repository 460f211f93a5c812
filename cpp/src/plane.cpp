#include "segment_internal.hpp"
#include "sgbot/segment.hpp"

#include <Eigen/Eigenvalues>

#include <cmath>
#include <stdexcept>
#include <string>

namespace sgbot {

namespace {

constexpr double kDegree = 3.14159265358979323846 / 180.0;

bool finite_row(const PointsView& points, Index i) {
  return std::isfinite(points(i, 0)) && std::isfinite(points(i, 1)) && std::isfinite(points(i, 2));
}

// Orients (a, b, c, d) so that the viewpoint lies on the positive side (n . v + d >= 0).
Eigen::Vector4d towards(const Eigen::Vector4d& plane, const Eigen::Vector3d& viewpoint) {
  return plane.head<3>().dot(viewpoint) + plane[3] < 0.0 ? Eigen::Vector4d(-plane) : plane;
}

}  // namespace

namespace detail {

std::optional<Eigen::Vector4d> PlaneMoments::plane() const {
  if (count < 3.0) return std::nullopt;
  const Eigen::Vector3d mean = sum / count;
  const Eigen::Matrix3d covariance = outer / count - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(covariance);
  // Eigenvalues ascending: a line (two near-zero eigenvalues) has no plane.
  if (!(solver.eigenvalues()(1) > 1e-12)) return std::nullopt;
  const Eigen::Vector3d normal = solver.eigenvectors().col(0).normalized();
  if (!normal.allFinite()) return std::nullopt;
  return Eigen::Vector4d(normal.x(), normal.y(), normal.z(), -normal.dot(mean));
}

}  // namespace detail

void check_plane_options(const PlaneFitOptions& o) {
  if (!(o.distance > 0.0) || !std::isfinite(o.distance))
    throw std::invalid_argument("distance must be a positive finite number of metres, got " +
                                std::to_string(o.distance));
  if (o.iterations < 1) throw std::invalid_argument("iterations must be >= 1");
  if (o.refine_iterations < 0) throw std::invalid_argument("refine_iterations must be >= 0");
  if (!o.viewpoint.allFinite()) throw std::invalid_argument("viewpoint must be finite");
  if (o.axis) {
    if (!o.axis->allFinite() || !(o.axis->norm() > 0.0))
      throw std::invalid_argument("axis must be a finite non-zero 3-vector");
    if (!(o.max_angle_deg > 0.0) || !(o.max_angle_deg <= 90.0))
      throw std::invalid_argument("max_angle_deg must be in (0, 90], got " + std::to_string(o.max_angle_deg));
  }
}

PlaneFit fit_plane(const PointsView& points, const PlaneFitOptions& o) {
  check_plane_options(o);
  std::vector<Index> finite;
  finite.reserve(static_cast<std::size_t>(points.rows()));
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (Index i = 0; i < points.rows(); ++i) {
    if (!finite_row(points, i)) continue;
    finite.push_back(i);
    centre += points.row(i).transpose();
  }
  if (finite.size() < 3)
    throw std::domain_error("no plane found: points must hold at least 3 finite points, got " +
                            std::to_string(finite.size()));
  centre /= static_cast<double>(finite.size());
  // PCL works in float: centre the points first so that far-off coordinates keep their precision.
  std::vector<float> xyz(3 * finite.size());
  for (std::size_t k = 0; k < finite.size(); ++k)
    for (int c = 0; c < 3; ++c)
      xyz[3 * k + static_cast<std::size_t>(c)] = static_cast<float>(points(finite[k], c) - centre[c]);
  const std::optional<Eigen::Vector4d> found =
      detail::ransac_plane(xyz, detail::seeded_order(finite.size(), o.seed), o.distance, o.iterations, o.axis,
                           o.max_angle_deg * kDegree);
  if (!found)
    throw std::domain_error("no plane found: RANSAC found no plane within distance " +
                            std::to_string(o.distance) + " m" + (o.axis ? " and max_angle_deg of axis" : ""));
  Eigen::Vector4d plane = *found;
  plane[3] -= plane.head<3>().dot(centre);

  auto distance_of = [&](const Eigen::Vector4d& q, Index i) {
    return q.head<3>().dot(points.row(i).transpose()) + q[3];
  };
  for (int round = 0; round < o.refine_iterations; ++round) {
    detail::PlaneMoments moments;
    for (Index i : finite)
      if (std::abs(distance_of(plane, i)) <= o.distance)
        moments.add(points(i, 0), points(i, 1), points(i, 2));
    const std::optional<Eigen::Vector4d> refit = moments.plane();
    // A refit that leaves the axis cone (or degenerates) keeps the previous plane.
    if (!refit || (o.axis && detail::normal_axis_angle_deg(refit->head<3>(), *o.axis) > o.max_angle_deg))
      break;
    plane = *refit;
  }
  plane = towards(plane, o.viewpoint);

  PlaneFit fit;
  fit.normal = plane.head<3>();
  fit.offset = plane[3];
  for (Index i : finite)
    if (std::abs(distance_of(plane, i)) <= o.distance) fit.inliers.push_back(i);
  return fit;
}

}  // namespace sgbot
