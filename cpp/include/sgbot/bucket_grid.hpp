// A uniform bucket grid over a fixed point set, answering exact nearest-neighbour queries bounded by a
// radius. It is the workhorse of ICP and occupancy: both only care about neighbours closer than a known
// bound (the maximum correspondence distance, the occupancy threshold, the best distance found so far),
// and with a good bound -- e.g. the distance to last iteration's correspondence -- a query touches a
// handful of cells instead of walking a tree. Exact: a returned neighbour is always the true nearest one
// among points closer than the bound.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace sgbot {

template <int Dim>
class BucketGrid {
 public:
  using Vec = Eigen::Matrix<double, Dim, 1>;

  struct Hit {
    std::int32_t index = -1;  ///< index into the original points, -1 when nothing is within the bound
    double distance_sq = std::numeric_limits<double>::infinity();
  };

  BucketGrid() = default;

  /// Builds the grid over `points` (row-major, `stride` doubles per point; the first Dim are used).
  /// `cell_size` <= 0 picks one from the point density. The cell count is capped at `max_cells`.
  BucketGrid(const double* points, std::int64_t count, int stride, double cell_size = 0.0,
             std::int64_t max_cells = std::int64_t{1} << 21) {
    build(points, count, stride, cell_size, max_cells);
  }

  void build(const double* points, std::int64_t count, int stride, double cell_size, std::int64_t max_cells) {
    count_ = count;
    points_.resize(static_cast<std::size_t>(count) * Dim);
    original_index_.resize(static_cast<std::size_t>(count));
    if (count == 0) {
      dims_.setZero();
      cell_start_.assign(1, 0);
      return;
    }
    lo_ = Vec::Constant(std::numeric_limits<double>::infinity());
    hi_ = -lo_;
    for (std::int64_t i = 0; i < count; ++i) {
      const Eigen::Map<const Vec> p(points + i * stride);
      lo_ = lo_.cwiseMin(p);
      hi_ = hi_.cwiseMax(p);
    }
    const Vec extent = (hi_ - lo_).cwiseMax(1e-9);
    if (!(cell_size > 0.0)) cell_size = density_cell_size(extent, count);
    // Grow the cell until the grid fits the budget.
    for (;;) {
      std::int64_t cells = 1;
      for (int d = 0; d < Dim; ++d) {
        dims_[d] = static_cast<std::int64_t>(std::floor(extent[d] / cell_size)) + 1;
        cells *= dims_[d];
      }
      if (cells <= max_cells) break;
      cell_size *= 1.25;
    }
    cell_ = cell_size;
    inv_cell_ = 1.0 / cell_size;
    strides_[0] = 1;
    for (int d = 1; d < Dim; ++d) strides_[d] = strides_[d - 1] * dims_[d - 1];
    const std::int64_t num_cells = strides_[Dim - 1] * dims_[Dim - 1];

    // Counting sort of points by cell: the points of one cell are contiguous in memory.
    std::vector<std::int64_t> cell_of(static_cast<std::size_t>(count));
    cell_start_.assign(static_cast<std::size_t>(num_cells) + 1, 0);
    for (std::int64_t i = 0; i < count; ++i) {
      const Eigen::Map<const Vec> p(points + i * stride);
      std::int64_t c = 0;
      for (int d = 0; d < Dim; ++d) c += clamp_coord(p[d], d) * strides_[d];
      cell_of[static_cast<std::size_t>(i)] = c;
      ++cell_start_[static_cast<std::size_t>(c) + 1];
    }
    for (std::int64_t c = 0; c < num_cells; ++c) cell_start_[c + 1] += cell_start_[c];
    std::vector<std::int32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
    for (std::int64_t i = 0; i < count; ++i) {
      const std::int32_t slot = fill[static_cast<std::size_t>(cell_of[static_cast<std::size_t>(i)])]++;
      for (int d = 0; d < Dim; ++d)
        points_[static_cast<std::size_t>(slot) * Dim + d] = points[i * stride + d];
      original_index_[static_cast<std::size_t>(slot)] = static_cast<std::int32_t>(i);
    }
  }

  std::int64_t size() const { return count_; }
  double cell_size() const { return cell_; }
  const Vec& lower() const { return lo_; }
  const Vec& upper() const { return hi_; }

  /// Point `slot` in grid order (see `nearest`, whose hints and results use grid slots).
  Eigen::Map<const Vec> slot_point(std::int32_t slot) const {
    return Eigen::Map<const Vec>(points_.data() + static_cast<std::size_t>(slot) * Dim);
  }
  std::int32_t original_index(std::int32_t slot) const {
    return original_index_[static_cast<std::size_t>(slot)];
  }

  /// Squared distance from x to the bounding box of the points (0 inside).
  double box_distance_sq(const Vec& x) const {
    double s = 0.0;
    for (int d = 0; d < Dim; ++d) {
      const double e = std::max({lo_[d] - x[d], 0.0, x[d] - hi_[d]});
      s += e * e;
    }
    return s;
  }

  /// Exact nearest point to x among those strictly closer than sqrt(bound_sq). Returns the grid slot
  /// (not the original index; see original_index) or -1. `hint_slot` >= 0 seeds the bound with a known
  /// point, which is what makes repeated queries from slowly moving points cheap.
  Hit nearest_slot(const Vec& x, double bound_sq, std::int32_t hint_slot = -1) const {
    Hit best;
    best.distance_sq = bound_sq;
    if (count_ == 0) return best;
    if (hint_slot >= 0) {
      const double d2 = (slot_point(hint_slot) - x).squaredNorm();
      if (d2 < best.distance_sq) {
        best.distance_sq = d2;
        best.index = hint_slot;
      }
    }
    if (box_distance_sq(x) >= best.distance_sq) return best;
    // Grow the search cube from one cell: every point within r of x lies in the cube of half-width r,
    // so a best distance <= r is final. Most queries end in the first cube, far cheaper than scanning
    // the whole bound at once; the inner cells rescanned while growing cost at most a fraction more.
    const double limit = std::sqrt(best.distance_sq);  // may be +inf
    for (double r = cell_;; r *= 2.0) {
      if (r >= limit) {
        scan(x, std::sqrt(best.distance_sq), best);
        return best;
      }
      scan(x, r, best);
      if (best.index >= 0 && best.distance_sq <= r * r) return best;
    }
  }

 private:
  static double density_cell_size(const Vec& extent, std::int64_t count) {
    // Aim for a few points per occupied cell. Points of a scanned object lie on a surface (3-D) or
    // fill a footprint (2-D), so estimate the measure they cover from the box's faces or area.
    double measure = 0.0;
    if constexpr (Dim == 3) {
      measure = 2.0 * (extent[0] * extent[1] + extent[1] * extent[2] + extent[0] * extent[2]);
    } else if constexpr (Dim == 2) {
      measure = extent[0] * extent[1];
    } else {
      measure = extent.prod();
    }
    const double per_point = measure / static_cast<double>(count);
    const double c = std::pow(per_point * 2.0, 1.0 / static_cast<double>(Dim - (Dim == 3 ? 1 : 0)));
    return std::max(c, extent.maxCoeff() * 1e-4);
  }

  std::int64_t clamp_coord(double v, int d) const {
    const double g = std::floor((v - lo_[d]) * inv_cell_);
    if (!(g > 0.0)) return 0;
    const std::int64_t c = static_cast<std::int64_t>(g);
    return c >= dims_[d] ? dims_[d] - 1 : c;
  }

  // Visits every cell meeting the cube [x - r, x + r] and keeps the closest point below best.
  void scan(const Vec& x, double r, Hit& best) const {
    std::int64_t first[Dim], last[Dim];
    for (int d = 0; d < Dim; ++d) {
      first[d] = clamp_coord(x[d] - r, d);
      last[d] = clamp_coord(x[d] + r, d);
    }
    if constexpr (Dim == 3) {
      for (std::int64_t k = first[2]; k <= last[2]; ++k)
        for (std::int64_t j = first[1]; j <= last[1]; ++j) {
          const std::int64_t row = k * strides_[2] + j * strides_[1];
          scan_run(x, row + first[0], row + last[0], best);
        }
    } else if constexpr (Dim == 2) {
      for (std::int64_t j = first[1]; j <= last[1]; ++j) {
        const std::int64_t row = j * strides_[1];
        scan_run(x, row + first[0], row + last[0], best);
      }
    } else {
      static_assert(Dim == 2 || Dim == 3, "BucketGrid supports 2-D and 3-D points");
    }
  }

  // Cells [c0, c1] along x are adjacent in memory, and so are their points.
  void scan_run(const Vec& x, std::int64_t c0, std::int64_t c1, Hit& best) const {
    const std::int32_t begin = cell_start_[static_cast<std::size_t>(c0)];
    const std::int32_t end = cell_start_[static_cast<std::size_t>(c1) + 1];
    const double* p = points_.data() + static_cast<std::size_t>(begin) * Dim;
    for (std::int32_t s = begin; s < end; ++s, p += Dim) {
      double d2 = 0.0;
      for (int d = 0; d < Dim; ++d) {
        const double e = p[d] - x[d];
        d2 += e * e;
      }
      // Ties go to the lower slot, so the answer does not depend on the hint or the scan order.
      if (d2 < best.distance_sq || (d2 == best.distance_sq && s < best.index)) {
        best.distance_sq = d2;
        best.index = s;
      }
    }
  }

  std::int64_t count_ = 0;
  Vec lo_ = Vec::Zero(), hi_ = Vec::Zero();
  double cell_ = 1.0, inv_cell_ = 1.0;
  Eigen::Matrix<std::int64_t, Dim, 1> dims_ = Eigen::Matrix<std::int64_t, Dim, 1>::Zero();
  std::int64_t strides_[Dim] = {};
  std::vector<double> points_;                // Dim doubles per point, sorted by cell
  std::vector<std::int32_t> original_index_;  // grid slot -> input index
  std::vector<std::int32_t> cell_start_;      // CSR offsets, num_cells + 1
};

}  // namespace sgbot
