// A 3-D KD-tree (nanoflann) built once over a copy of a cloud and queried many times.
// Queries are const and thread-safe; batch queries split over `num_threads`.
#pragma once

#include "sgbot/types.hpp"

#include <memory>
#include <vector>

namespace sgbot {

class KDTree {
 public:
  explicit KDTree(const PointsView& points, int leaf_size = 16);
  ~KDTree();
  KDTree(KDTree&&) noexcept;
  KDTree& operator=(KDTree&&) noexcept;
  KDTree(const KDTree&) = delete;
  KDTree& operator=(const KDTree&) = delete;

  Index size() const;
  const Points3& points() const;

  /// k nearest neighbours of every query, sorted by distance. Rows of `distances` (metres, not squared)
  /// and `indices` are (M, k); neighbours farther than `max_distance` and missing ones (k > N) come back
  /// as +inf / -1.
  void query(const PointsView& queries, int k, double max_distance, int num_threads,
             std::vector<double>& distances, std::vector<Index>& indices) const;

  /// Every point strictly closer than `radius` (metres) to every query, CSR-packed: the neighbours of query
  /// i are indices[offsets[i] .. offsets[i+1]), sorted by distance when `sort` is set.
  void query_radius(const PointsView& queries, double radius, bool sort, int num_threads,
                    std::vector<Index>& indices, std::vector<double>& distances,
                    std::vector<Index>& offsets) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sgbot
