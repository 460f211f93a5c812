// Internal to the plane fit and the table-top segmentation: the PCL RANSAC call (plane_ransac.cpp, the
// one translation unit that includes PCL, which compiles slowly), least-squares plane moments and the
// clustering into caller-owned buffers.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <optional>
#include <vector>

namespace sgbot::detail {

/// PCL SACSegmentation (SAC_RANSAC, SACMODEL_PLANE, or SACMODEL_PERPENDICULAR_PLANE with an axis) on
/// the points xyz[3 i .. 3 i + 2] for i in `order` (the order seeds PCL's sampler: it draws from the
/// candidates by position). One thread, PCL's constant seed. The plane (a, b, c, d) with a unit
/// normal of either sign, or nothing when PCL finds no model.
std::optional<Eigen::Vector4d> ransac_plane(const std::vector<float>& xyz, const std::vector<int>& order,
                                            double distance, int iterations,
                                            const std::optional<Eigen::Vector3d>& axis, double max_angle_rad);

/// 0 .. n-1 in an order fixed by `seed` (Fisher-Yates on splitmix64: the same on every platform, unlike
/// std::shuffle).
inline std::vector<int> seeded_order(std::size_t n, std::uint64_t seed) {
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::uint64_t state = seed;
  for (std::size_t i = n; i > 1; --i) {
    state += 0x9e3779b97f4a7c15ULL;
    std::uint64_t z = state;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    std::swap(order[i - 1], order[static_cast<std::size_t>(z % i)]);
  }
  return order;
}

/// Running first and second moments of points: the least-squares plane is through their mean with the
/// normal along the covariance's smallest eigenvector.
struct PlaneMoments {
  double count = 0.0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();

  void add(double x, double y, double z) {
    const Eigen::Vector3d p(x, y, z);
    count += 1.0;
    sum += p;
    outer.noalias() += p * p.transpose();
  }
  void merge(const PlaneMoments& other) {
    count += other.count;
    sum += other.sum;
    outer += other.outer;
  }
  /// (a, b, c, d) with a unit normal, or nothing for fewer than 3 points or a degenerate spread.
  /// (Defined in plane.cpp: the eigen-solver's headers stay out of the table-top translation unit.)
  std::optional<Eigen::Vector4d> plane() const;
};

/// Degrees between the plane's normal and the axis, ignoring sign (0..90).
inline double normal_axis_angle_deg(const Eigen::Vector3d& normal, const Eigen::Vector3d& axis) {
  const double c = std::abs(normal.normalized().dot(axis.normalized()));
  return std::acos(std::min(1.0, c)) * 180.0 / 3.14159265358979323846;
}

/// cluster_organised (sgbot/segment.hpp) into `labels`, with `parent` and `size` as scratch (resized to
/// H * W; a caller that keeps them between frames saves their allocation). Returns the cluster count.
int cluster_organised_into(int height, int width, const float* points, const std::uint8_t* mask,
                           const float* colour, double neighbour_distance, double edge_colour, int min_pixels,
                           std::vector<std::int32_t>& parent, std::vector<std::int32_t>& size,
                           std::vector<std::int32_t>& labels);

}  // namespace sgbot::detail
