// Deterministic synthetic clouds for the micro-benchmarks.
#pragma once

#include "sgbot/types.hpp"

#include <random>

namespace sgbot::bench {

/// `count` points on an asymmetric ellipsoid surface (a mug-sized blob with a bump), metres.
Points3 blob_surface(int count, std::uint32_t seed);

/// The points of `cloud` facing +z (a partial view), transformed by T and with Gaussian noise.
Points3 partial_view(const Points3& cloud, const Transform& T, double noise, int max_points,
                     std::uint32_t seed);

Transform random_pose(std::uint32_t seed, double max_angle, double max_shift);

}  // namespace sgbot::bench
