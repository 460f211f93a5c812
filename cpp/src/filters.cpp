#include "sgbot/filters.hpp"

#include "sgbot/kdtree.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace sgbot {

namespace {

// Open-addressing hash table from voxel coordinates to an output slot, sized to a power of two above
// twice the point count: no rehashing, one probe in most lookups.
class VoxelTable {
 public:
  explicit VoxelTable(std::size_t expected) {
    std::size_t cap = 16;
    while (cap < 2 * expected) cap <<= 1;
    mask_ = cap - 1;
    keys_.resize(cap);
    slots_.assign(cap, -1);
  }
  // Returns the slot for `key`, inserting `next` when it is new.
  std::int64_t find_or_insert(const std::array<std::int64_t, 3>& key, std::int64_t next, bool& inserted) {
    std::uint64_t h = static_cast<std::uint64_t>(key[0]) * 0x9E3779B97F4A7C15ULL;
    h ^= static_cast<std::uint64_t>(key[1]) * 0xC2B2AE3D27D4EB4FULL + (h << 6) + (h >> 2);
    h ^= static_cast<std::uint64_t>(key[2]) * 0x165667B19E3779F9ULL + (h << 6) + (h >> 2);
    for (std::size_t i = static_cast<std::size_t>(h ^ (h >> 29)) & mask_;; i = (i + 1) & mask_) {
      if (slots_[i] < 0) {
        keys_[i] = key;
        slots_[i] = next;
        inserted = true;
        return next;
      }
      if (keys_[i] == key) {
        inserted = false;
        return slots_[i];
      }
    }
  }

 private:
  std::size_t mask_ = 0;
  std::vector<std::array<std::int64_t, 3>> keys_;
  std::vector<std::int64_t> slots_;
};

}  // namespace

Points3 voxel_downsample(const PointsView& points, double voxel_size) {
  if (!(voxel_size > 0.0) || !std::isfinite(voxel_size))
    throw std::invalid_argument("voxel_size must be a positive finite length in metres, got " +
                                std::to_string(voxel_size));
  require_finite(points, "points");
  const Index n = points.rows();
  const double inv = 1.0 / voxel_size;
  // Voxel indices must fit comfortably in int64.
  const double limit = 4.0e18;
  VoxelTable table(static_cast<std::size_t>(n));
  std::vector<Eigen::Vector4d> sums;  // x, y, z, count
  sums.reserve(static_cast<std::size_t>(std::min<Index>(n, 1 << 16)));
  for (Index i = 0; i < n; ++i) {
    std::array<std::int64_t, 3> key;
    for (int d = 0; d < 3; ++d) {
      const double g = std::floor(points(i, d) * inv);
      if (std::abs(g) > limit)
        throw std::invalid_argument(
            "voxel_size is too small for the extent of points (voxel index overflow)");
      key[static_cast<std::size_t>(d)] = static_cast<std::int64_t>(g);
    }
    bool inserted = false;
    const std::int64_t slot = table.find_or_insert(key, static_cast<std::int64_t>(sums.size()), inserted);
    if (inserted) sums.emplace_back(Eigen::Vector4d::Zero());
    Eigen::Vector4d& s = sums[static_cast<std::size_t>(slot)];
    s[0] += points(i, 0);
    s[1] += points(i, 1);
    s[2] += points(i, 2);
    s[3] += 1.0;
  }
  Points3 out(static_cast<Index>(sums.size()), 3);
  for (std::size_t v = 0; v < sums.size(); ++v)
    out.row(static_cast<Index>(v)) = sums[v].head<3>().transpose() / sums[v][3];
  return out;
}

OutlierResult remove_statistical_outliers(const PointsView& points, int k, double std_ratio,
                                          int num_threads) {
  if (k < 1) throw std::invalid_argument("k must be >= 1, got " + std::to_string(k));
  if (!(std_ratio >= 0.0) || !std::isfinite(std_ratio))
    throw std::invalid_argument("std_ratio must be a finite number >= 0");
  require_finite(points, "points");
  const Index n = points.rows();
  OutlierResult result;
  result.mean_distance.assign(static_cast<std::size_t>(n), 0.0);
  if (n < k + 1) {  // too few points for the statistic: keep everything
    result.points = points;
    result.kept.resize(static_cast<std::size_t>(n));
    std::iota(result.kept.begin(), result.kept.end(), Index{0});
    return result;
  }
  const KDTree tree(points);
  std::vector<double> distances;
  std::vector<Index> indices;
  tree.query(points, k + 1, std::numeric_limits<double>::infinity(), num_threads, distances, indices);
  double sum = 0.0, sum_sq = 0.0;
  for (Index i = 0; i < n; ++i) {
    double m = 0.0;  // column 0 is the point itself (distance 0), unless duplicates tie with it
    for (int j = 1; j <= k; ++j) m += distances[static_cast<std::size_t>(i * (k + 1) + j)];
    m /= k;
    result.mean_distance[static_cast<std::size_t>(i)] = m;
    sum += m;
    sum_sq += m * m;
  }
  const double mean = sum / static_cast<double>(n);
  const double var = std::max(0.0, sum_sq / static_cast<double>(n) - mean * mean);
  const double threshold =
      mean + std_ratio * std::sqrt(var * static_cast<double>(n) / std::max<Index>(n - 1, 1));
  for (Index i = 0; i < n; ++i)
    if (result.mean_distance[static_cast<std::size_t>(i)] <= threshold) result.kept.push_back(i);
  result.points.resize(static_cast<Index>(result.kept.size()), 3);
  for (std::size_t j = 0; j < result.kept.size(); ++j)
    result.points.row(static_cast<Index>(j)) = points.row(result.kept[j]);
  return result;
}

namespace {

// nearest[i] = min(nearest[i], |p_i - c|^2) for every point; returns the largest nearest[i]. The hot
// loop of farthest-point sampling: two points per step on x86-64 (SSE2, part of the architecture).
// Same values either way.
double update_nearest(const double* xs, const double* ys, const double* zs, double* nearest, std::size_t n,
                      double cx, double cy, double cz) {
  std::size_t i = 0;
  double far_d = -1.0;
#if defined(__SSE2__)
  const __m128d vx = _mm_set1_pd(cx), vy = _mm_set1_pd(cy), vz = _mm_set1_pd(cz);
  __m128d far = _mm_set1_pd(-1.0);
  for (; i + 2 <= n; i += 2) {
    const __m128d dx = _mm_sub_pd(_mm_loadu_pd(xs + i), vx);
    const __m128d dy = _mm_sub_pd(_mm_loadu_pd(ys + i), vy);
    const __m128d dz = _mm_sub_pd(_mm_loadu_pd(zs + i), vz);
    const __m128d d = _mm_add_pd(_mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy)), _mm_mul_pd(dz, dz));
    const __m128d m = _mm_min_pd(d, _mm_loadu_pd(nearest + i));
    _mm_storeu_pd(nearest + i, m);
    far = _mm_max_pd(far, m);
  }
  double lanes[2];
  _mm_storeu_pd(lanes, far);
  far_d = std::max(lanes[0], lanes[1]);
#endif
  for (; i < n; ++i) {
    const double dx = xs[i] - cx, dy = ys[i] - cy, dz = zs[i] - cz;
    const double d = dx * dx + dy * dy + dz * dz;
    nearest[i] = d < nearest[i] ? d : nearest[i];
    far_d = std::max(far_d, nearest[i]);
  }
  return far_d;
}

}  // namespace

std::vector<Index> farthest_point_sampling(const PointsView& points, Index count, Index start_index) {
  const Index n = points.rows();
  if (count < 0) throw std::invalid_argument("count must be >= 0, got " + std::to_string(count));
  if (count == 0) return {};
  if (n == 0) throw std::invalid_argument("points must hold at least one point to sample from");
  if (start_index < 0 || start_index >= n)
    throw std::invalid_argument("start_index must be in [0, N) with N = " + std::to_string(n));
  require_finite(points, "points");
  const Index take = std::min(count, n);
  std::vector<Index> order;
  order.reserve(static_cast<std::size_t>(count));
  // Coordinates one axis per array, so the update runs two points at a time; the arg-max is found
  // afterwards from the maximum. (Carried through every point, it held the loop at ~4 ns per point
  // and pick, against ~2 ns now: a visible serial share of `match`, whose coarse sample is drawn here.)
  const std::size_t m = static_cast<std::size_t>(n);
  std::vector<double> xs(m), ys(m), zs(m);
  for (std::size_t i = 0; i < m; ++i) {
    const Index r = static_cast<Index>(i);
    xs[i] = points(r, 0);
    ys[i] = points(r, 1);
    zs[i] = points(r, 2);
  }
  std::vector<double> nearest(m, std::numeric_limits<double>::infinity());
  Index current = start_index;
  for (Index s = 0; s < take; ++s) {
    order.push_back(current);
    const std::size_t c = static_cast<std::size_t>(current);
    const double cx = xs[c], cy = ys[c], cz = zs[c];
    double* const near = nearest.data();
    const double far_d = update_nearest(xs.data(), ys.data(), zs.data(), near, m, cx, cy, cz);
    std::size_t far_i = 0;
    while (near[far_i] != far_d) ++far_i;  // the first point at the maximum: ties keep the lower index
    current = static_cast<Index>(far_i);
  }
  for (Index s = take; s < count; ++s) order.push_back(order[static_cast<std::size_t>(s % take)]);
  return order;
}

}  // namespace sgbot
