// Common array types of the sgbot core.
//
// Points are (N, 3) row-major float64 matrices: the memory layout of a C-contiguous NumPy array, so the
// bindings can map Python arrays without copying. Transforms are 4x4 homogeneous matrices; `T_a_b` maps
// points from frame b into frame a.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <vector>

namespace sgbot {

using Points3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using PointsView = Eigen::Map<const Points3>;
using Transform = Eigen::Matrix4d;
using Index = std::int64_t;

/// A view of (N, 3) points from a raw pointer (row-major, 3 doubles per point).
inline PointsView view_points(const double* data, Index rows) {
  return PointsView(data, rows, 3);
}

/// Throws std::invalid_argument naming `name` when any coordinate is NaN or infinite.
void require_finite(const PointsView& points, const char* name);

/// Throws std::invalid_argument naming `name` unless T is a finite rigid transform
/// (orthonormal rotation with det +1 to 1e-6, last row 0 0 0 1).
void require_rigid(const Transform& T, const char* name);

}  // namespace sgbot
