#include "sgbot/kdtree.hpp"

#include "sgbot/parallel.hpp"

#include <nanoflann.hpp>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace sgbot {

namespace {
// nanoflann's dataset adaptor over our own (N, 3) copy.
struct CloudAdaptor {
  const Points3* points;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(points->rows()); }
  double kdtree_get_pt(std::size_t i, std::size_t d) const {
    return (*points)(static_cast<Index>(i), static_cast<Index>(d));
  }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, CloudAdaptor>,
                                                 CloudAdaptor, 3, std::uint32_t>;
}  // namespace

struct KDTree::Impl {
  Points3 points;
  CloudAdaptor adaptor{nullptr};
  std::unique_ptr<Tree> tree;
};

KDTree::KDTree(const PointsView& points, int leaf_size) : impl_(std::make_unique<Impl>()) {
  if (leaf_size < 1) throw std::invalid_argument("leaf_size must be >= 1, got " + std::to_string(leaf_size));
  if (points.rows() > std::numeric_limits<std::int32_t>::max())
    throw std::invalid_argument("points must hold fewer than 2^31 points");
  require_finite(points, "points");
  impl_->points = points;
  impl_->adaptor.points = &impl_->points;
  impl_->tree = std::make_unique<Tree>(
      3, impl_->adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf_size)));
  if (impl_->points.rows() > 0) impl_->tree->buildIndex();
}

KDTree::~KDTree() = default;
KDTree::KDTree(KDTree&&) noexcept = default;
KDTree& KDTree::operator=(KDTree&&) noexcept = default;

Index KDTree::size() const {
  return impl_->points.rows();
}
const Points3& KDTree::points() const {
  return impl_->points;
}

void KDTree::query(const PointsView& queries, int k, double max_distance, int num_threads,
                   std::vector<double>& distances, std::vector<Index>& indices) const {
  if (k < 1) throw std::invalid_argument("k must be >= 1, got " + std::to_string(k));
  if (!(max_distance > 0.0)) throw std::invalid_argument("max_distance must be > 0");
  require_finite(queries, "x");
  const Index m = queries.rows();
  const std::size_t ku = static_cast<std::size_t>(k);
  distances.assign(static_cast<std::size_t>(m) * ku, std::numeric_limits<double>::infinity());
  indices.assign(static_cast<std::size_t>(m) * ku, -1);
  if (size() == 0 || m == 0) return;
  const double max_sq = std::isfinite(max_distance) ? max_distance * max_distance : max_distance;
  const std::size_t chunk = 256;
  const std::size_t chunks = (static_cast<std::size_t>(m) + chunk - 1) / chunk;
  parallel_for(chunks, num_threads, [&](std::size_t c) {
    std::vector<std::uint32_t> idx(ku);
    std::vector<double> d2(ku);
    const std::size_t end = std::min(static_cast<std::size_t>(m), (c + 1) * chunk);
    for (std::size_t i = c * chunk; i < end; ++i) {
      const std::size_t found = impl_->tree->knnSearch(queries.data() + i * 3, ku, idx.data(), d2.data());
      for (std::size_t j = 0; j < found; ++j) {
        if (d2[j] > max_sq) break;
        distances[i * ku + j] = std::sqrt(d2[j]);
        indices[i * ku + j] = idx[j];
      }
    }
  });
}

void KDTree::query_radius(const PointsView& queries, double radius, bool sort, int num_threads,
                          std::vector<Index>& indices, std::vector<double>& distances,
                          std::vector<Index>& offsets) const {
  if (!(radius >= 0.0) || !std::isfinite(radius))
    throw std::invalid_argument("r must be a finite radius >= 0");
  require_finite(queries, "x");
  const Index m = queries.rows();
  std::vector<std::vector<std::pair<std::uint32_t, double>>> found(static_cast<std::size_t>(m));
  if (size() > 0) {
    const double r2 = radius * radius;
    parallel_for(static_cast<std::size_t>(m), num_threads, [&](std::size_t i) {
      nanoflann::SearchParams params;
      params.sorted = sort;
      impl_->tree->radiusSearch(queries.data() + i * 3, r2, found[i], params);
    });
  }
  offsets.assign(static_cast<std::size_t>(m) + 1, 0);
  for (Index i = 0; i < m; ++i)
    offsets[static_cast<std::size_t>(i) + 1] =
        offsets[static_cast<std::size_t>(i)] + static_cast<Index>(found[static_cast<std::size_t>(i)].size());
  indices.resize(static_cast<std::size_t>(offsets.back()));
  distances.resize(static_cast<std::size_t>(offsets.back()));
  for (Index i = 0; i < m; ++i) {
    std::size_t o = static_cast<std::size_t>(offsets[static_cast<std::size_t>(i)]);
    for (const auto& [j, d2] : found[static_cast<std::size_t>(i)]) {
      indices[o] = j;
      distances[o++] = std::sqrt(d2);
    }
  }
}

}  // namespace sgbot
