// Connected components on the pixel grid with a 3-D distance and a colour-edge test per neighbour pair:
// union-find in one row-major sweep, each pixel joined with its left and upper neighbours.
#include "segment_internal.hpp"
#include "sgbot/segment.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace sgbot {

namespace {

// Union-find whose root is always the smallest pixel index of its set (the cluster's first pixel in
// row-major order), which makes the final ordering independent of the sweep's joining order.
struct PixelSets {
  std::vector<std::int32_t>& parent;

  std::int32_t find(std::int32_t i) {
    while (parent[static_cast<std::size_t>(i)] != i) {
      std::int32_t& p = parent[static_cast<std::size_t>(i)];
      p = parent[static_cast<std::size_t>(p)];  // path halving
      i = p;
    }
    return i;
  }
  void unite(std::int32_t a, std::int32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent[static_cast<std::size_t>(a)] = b;
  }
};

}  // namespace

std::vector<std::int32_t> cluster_organised(int height, int width, const float* points,
                                            const std::uint8_t* mask, const float* colour,
                                            double neighbour_distance, double edge_colour, int min_pixels,
                                            int* count) {
  std::vector<std::int32_t> parent, size, labels;
  const int found = detail::cluster_organised_into(height, width, points, mask, colour, neighbour_distance,
                                                   edge_colour, min_pixels, parent, size, labels);
  if (count) *count = found;
  return labels;
}

namespace detail {

int cluster_organised_into(int height, int width, const float* points, const std::uint8_t* mask,
                           const float* colour, double neighbour_distance, double edge_colour, int min_pixels,
                           std::vector<std::int32_t>& parent, std::vector<std::int32_t>& size,
                           std::vector<std::int32_t>& labels) {
  if (height <= 0 || width <= 0)
    throw std::invalid_argument("cluster_organised: the image must be non-empty");
  if (points == nullptr || mask == nullptr)
    throw std::invalid_argument("cluster_organised: points and mask are required");
  if (!(neighbour_distance > 0.0)) throw std::invalid_argument("neighbour_distance must be > 0");
  if (!(edge_colour > 0.0)) throw std::invalid_argument("edge_colour must be > 0 (inf turns it off)");
  const std::size_t n = static_cast<std::size_t>(height) * static_cast<std::size_t>(width);
  if (n > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max()))
    throw std::invalid_argument("cluster_organised: the image has too many pixels");
  const float reach2 = static_cast<float>(neighbour_distance * neighbour_distance);
  const bool use_colour = colour != nullptr && std::isfinite(edge_colour);
  const float edge = static_cast<float>(edge_colour);

  auto joinable = [&](std::size_t a, std::size_t b) {
    const float* pa = points + 3 * a;
    const float* pb = points + 3 * b;
    const float dx = pa[0] - pb[0], dy = pa[1] - pb[1], dz = pa[2] - pb[2];
    if (!(dx * dx + dy * dy + dz * dz < reach2)) return false;  // NaN points never join
    if (!use_colour) return true;
    const float* ca = colour + 3 * a;
    const float* cb = colour + 3 * b;
    return std::abs(ca[0] - cb[0]) < edge && std::abs(ca[1] - cb[1]) < edge && std::abs(ca[2] - cb[2]) < edge;
  };

  parent.resize(n);
  PixelSets sets{parent};
  for (std::size_t i = 0; i < n; ++i) sets.parent[i] = static_cast<std::int32_t>(i);
  const std::size_t W = static_cast<std::size_t>(width);
  for (std::size_t v = 0; v < static_cast<std::size_t>(height); ++v) {
    for (std::size_t u = 0; u < W; ++u) {
      const std::size_t i = v * W + u;
      if (!mask[i]) continue;
      if (u > 0 && mask[i - 1] && joinable(i, i - 1))
        sets.unite(static_cast<std::int32_t>(i), static_cast<std::int32_t>(i - 1));
      if (v > 0 && mask[i - W] && joinable(i, i - W))
        sets.unite(static_cast<std::int32_t>(i), static_cast<std::int32_t>(i - W));
    }
  }

  // Sizes per root, then roots ordered by size (descending) and first pixel.
  size.assign(n, 0);
  for (std::size_t i = 0; i < n; ++i)
    if (mask[i]) ++size[static_cast<std::size_t>(sets.find(static_cast<std::int32_t>(i)))];
  std::vector<std::int32_t> roots;
  for (std::size_t i = 0; i < n; ++i)
    if (mask[i] && sets.parent[i] == static_cast<std::int32_t>(i) && size[i] >= std::max(min_pixels, 1))
      roots.push_back(static_cast<std::int32_t>(i));
  std::sort(roots.begin(), roots.end(), [&](std::int32_t a, std::int32_t b) {
    const std::int32_t sa = size[static_cast<std::size_t>(a)], sb = size[static_cast<std::size_t>(b)];
    return sa != sb ? sa > sb : a < b;
  });
  // Reuse `size` as the root -> label table (-1: dropped).
  std::vector<std::int32_t>& label_of_root = size;
  std::fill(label_of_root.begin(), label_of_root.end(), -1);
  for (std::size_t k = 0; k < roots.size(); ++k)
    label_of_root[static_cast<std::size_t>(roots[k])] = static_cast<std::int32_t>(k);
  labels.assign(n, -1);
  for (std::size_t i = 0; i < n; ++i)
    if (mask[i]) labels[i] = label_of_root[static_cast<std::size_t>(sets.find(static_cast<std::int32_t>(i)))];
  return static_cast<int>(roots.size());
}

}  // namespace detail

}  // namespace sgbot
