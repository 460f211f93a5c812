// Brute-force oracles and seeded random clouds shared by the C++ tests.
#pragma once

#include "sgbot/types.hpp"

#include <limits>
#include <random>
#include <utility>

namespace sgbot::test {

inline Points3 random_cloud(Index n, std::uint32_t seed, double scale = 1.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-scale, scale);
  Points3 p(n, 3);
  for (Index i = 0; i < n; ++i) p.row(i) << u(rng), u(rng), u(rng);
  return p;
}

/// Points on an asymmetric blob surface (distinct extents and a bump), metres.
inline Points3 blob(Index n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  Points3 p(n, 3);
  for (Index i = 0; i < n; ++i) {
    Eigen::Vector3d v(g(rng), g(rng), g(rng));
    v = v.normalized().cwiseProduct(Eigen::Vector3d(0.08, 0.05, 0.03));
    if (v.x() > 0.04) v.z() += 0.03;
    p.row(i) = v.transpose();
  }
  return p;
}

/// Nearest point of `cloud` to x over the first `dim` coordinates: (index, squared distance).
inline std::pair<Index, double> brute_nearest(const Points3& cloud, const Eigen::Vector3d& x, int dim = 3) {
  Index best = -1;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (Index i = 0; i < cloud.rows(); ++i) {
    double d2 = 0.0;
    for (int d = 0; d < dim; ++d) d2 += (cloud(i, d) - x[d]) * (cloud(i, d) - x[d]);
    if (d2 < best_d2) {
      best_d2 = d2;
      best = i;
    }
  }
  return {best, best_d2};
}

inline Transform pose(double rx, double ry, double rz, const Eigen::Vector3d& t) {
  Transform T = Transform::Identity();
  T.topLeftCorner<3, 3>() =
      (Eigen::AngleAxisd(rz, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(ry, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(rx, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  T.topRightCorner<3, 1>() = t;
  return T;
}

inline Points3 apply(const Transform& T, const Points3& p) {
  return (p * T.topLeftCorner<3, 3>().transpose()).rowwise() + T.topRightCorner<3, 1>().transpose();
}

}  // namespace sgbot::test
