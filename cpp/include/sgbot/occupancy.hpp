// Occupancy: how close a candidate goal cloud comes to the clouds of the objects on the table.
//
// Distances are exact nearest point-to-point distances, either in 3-D or with both clouds projected
// on the table plane (world z-up: drop z). A goal is blocked by an object when that distance is below
// the threshold sigma. Searches are bounded by `max_distance`: anything farther comes back as +inf,
// which lets box pre-tests skip far objects altogether.
#pragma once

#include "sgbot/types.hpp"

#include <memory>
#include <vector>

namespace sgbot {

/// Spatial indices over a fixed set of clouds (the current objects of one step), built once.
class OccupancyIndex {
 public:
  OccupancyIndex(const std::vector<PointsView>& clouds, bool projected, double max_distance);
  ~OccupancyIndex();
  OccupancyIndex(OccupancyIndex&&) noexcept;
  OccupancyIndex& operator=(OccupancyIndex&&) noexcept;

  std::size_t size() const;
  bool projected() const;
  double max_distance() const;

  /// Exact distance from `query` to cloud `j`, or +inf when it is >= max_distance or the cloud is empty.
  double distance(const PointsView& query, std::size_t j) const;

  /// (queries.size() x size()) row-major distance matrix; entries with skip[i * size() + j] set (if
  /// `skip` is non-empty) are +inf and not computed. Parallel over rows.
  std::vector<double> distance_matrix(const std::vector<PointsView>& queries, const std::vector<char>& skip,
                                      int num_threads) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sgbot
