#include "fixtures.hpp"

#include <algorithm>

namespace sgbot::bench {

Points3 blob_surface(int count, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  Points3 out(count, 3);
  for (int i = 0; i < count; ++i) {
    Eigen::Vector3d v(n(rng), n(rng), n(rng));
    v.normalize();
    v = v.cwiseProduct(Eigen::Vector3d(0.08, 0.05, 0.03));
    if (v.x() > 0.05) v.y() += 0.02;
    out.row(i) = v.transpose();
  }
  return out;
}

Points3 partial_view(const Points3& cloud, const Transform& T, double noise, int max_points,
                     std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, noise);
  Points3 out(std::min<Index>(cloud.rows(), max_points), 3);
  Index k = 0;
  for (Index i = 0; i < cloud.rows() && k < out.rows(); ++i) {
    if (cloud(i, 2) < -0.01) continue;
    const Eigen::Vector3d p = T.topLeftCorner<3, 3>() * cloud.row(i).transpose() + T.topRightCorner<3, 1>();
    out.row(k++) = (p + Eigen::Vector3d(n(rng), n(rng), n(rng))).transpose();
  }
  out.conservativeResize(k, 3);
  return out;
}

Transform random_pose(std::uint32_t seed, double max_angle, double max_shift) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
  Transform T = Transform::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(max_angle * u(rng), axis).toRotationMatrix();
  T.topRightCorner<3, 1>() = max_shift * Eigen::Vector3d(u(rng), u(rng), u(rng));
  return T;
}

}  // namespace sgbot::bench
