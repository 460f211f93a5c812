#include "sgbot/occupancy.hpp"

#include "sgbot/bucket_grid.hpp"
#include "sgbot/parallel.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace sgbot {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

template <int Dim>
double cloud_distance(const PointsView& query, const BucketGrid<Dim>& grid, double max_distance) {
  using Vec = typename BucketGrid<Dim>::Vec;
  if (grid.size() == 0 || query.rows() == 0) return kInf;
  double best = std::isfinite(max_distance) ? max_distance * max_distance : kInf;
  // Box pre-test: the query's bounding box against the cloud's.
  Vec lo = Vec::Constant(kInf), hi = Vec::Constant(-kInf);
  for (Index i = 0; i < query.rows(); ++i) {
    const Vec x = query.row(i).template head<Dim>().transpose();
    lo = lo.cwiseMin(x);
    hi = hi.cwiseMax(x);
  }
  double gap = 0.0;
  for (int d = 0; d < Dim; ++d) {
    const double e = std::max({grid.lower()[d] - hi[d], 0.0, lo[d] - grid.upper()[d]});
    gap += e * e;
  }
  if (gap >= best) return kInf;
  std::int32_t hint = -1;  // consecutive query points are usually neighbours: reuse the last answer
  bool found = false;
  for (Index i = 0; i < query.rows() && best > 0.0; ++i) {
    const Vec x = query.row(i).template head<Dim>().transpose();
    if (grid.box_distance_sq(x) >= best) continue;
    const auto hit = grid.nearest_slot(x, best, hint);
    if (hit.index >= 0) {
      hint = hit.index;
      if (hit.distance_sq < best || !found) {
        best = hit.distance_sq;
        found = true;
      }
    }
  }
  return found ? std::sqrt(best) : kInf;
}

}  // namespace

struct OccupancyIndex::Impl {
  bool projected = true;
  double max_distance = kInf;
  std::vector<BucketGrid<2>> grids2;
  std::vector<BucketGrid<3>> grids3;
};

OccupancyIndex::OccupancyIndex(const std::vector<PointsView>& clouds, bool projected, double max_distance)
    : impl_(std::make_unique<Impl>()) {
  if (!(max_distance > 0.0)) throw std::invalid_argument("max_distance must be > 0 (metres) or +inf");
  impl_->projected = projected;
  impl_->max_distance = max_distance;
  for (std::size_t j = 0; j < clouds.size(); ++j) {
    require_finite(clouds[j], ("others[" + std::to_string(j) + "]").c_str());
    if (clouds[j].rows() > std::numeric_limits<std::int32_t>::max())
      throw std::invalid_argument("each cloud must hold fewer than 2^31 points");
    // Points are (x, y, z) rows; the 2-D grid reads the first two coordinates of each row.
    if (projected)
      impl_->grids2.emplace_back(clouds[j].data(), clouds[j].rows(), 3);
    else
      impl_->grids3.emplace_back(clouds[j].data(), clouds[j].rows(), 3);
  }
}

OccupancyIndex::~OccupancyIndex() = default;
OccupancyIndex::OccupancyIndex(OccupancyIndex&&) noexcept = default;
OccupancyIndex& OccupancyIndex::operator=(OccupancyIndex&&) noexcept = default;

std::size_t OccupancyIndex::size() const {
  return impl_->projected ? impl_->grids2.size() : impl_->grids3.size();
}
bool OccupancyIndex::projected() const {
  return impl_->projected;
}
double OccupancyIndex::max_distance() const {
  return impl_->max_distance;
}

double OccupancyIndex::distance(const PointsView& query, std::size_t j) const {
  if (j >= size()) throw std::out_of_range("cloud index out of range");
  return impl_->projected ? cloud_distance<2>(query, impl_->grids2[j], impl_->max_distance)
                          : cloud_distance<3>(query, impl_->grids3[j], impl_->max_distance);
}

std::vector<double> OccupancyIndex::distance_matrix(const std::vector<PointsView>& queries,
                                                    const std::vector<char>& skip, int num_threads) const {
  const std::size_t m = size();
  if (!skip.empty() && skip.size() != queries.size() * m)
    throw std::invalid_argument("skip must have one entry per (query, cloud) pair");
  for (std::size_t i = 0; i < queries.size(); ++i)
    require_finite(queries[i], ("goals[" + std::to_string(i) + "]").c_str());
  std::vector<double> out(queries.size() * m, kInf);
  parallel_for(queries.size(), num_threads, [&](std::size_t i) {
    for (std::size_t j = 0; j < m; ++j)
      if (skip.empty() || !skip[i * m + j]) out[i * m + j] = distance(queries[i], j);
  });
  return out;
}

}  // namespace sgbot
