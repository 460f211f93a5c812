// Collision checks between convex hulls with FCL (GJK/EPA through libccd).
#pragma once

#include "sgbot/types.hpp"

#include <memory>
#include <vector>

namespace sgbot {

/// The convex hull of a point set (qhull), in the points' own frame, ready for FCL.
class ConvexHull {
 public:
  /// Throws std::invalid_argument when fewer than 4 points or all points are (nearly) coplanar.
  explicit ConvexHull(const PointsView& points);
  ~ConvexHull();
  ConvexHull(ConvexHull&&) noexcept;
  ConvexHull& operator=(ConvexHull&&) noexcept;

  const Points3& vertices() const;
  /// Triangles as vertex indices, (F, 3), outward-facing counter-clockwise.
  const std::vector<std::int32_t>& triangles() const;
  double volume() const;

  /// Whether the hulls intersect when placed at T_world_a and T_world_b.
  bool collide(const Transform& T_world_a, const ConvexHull& other, const Transform& T_world_b) const;
  /// Separation distance (metres) at those poses; 0 when they intersect.
  double distance(const Transform& T_world_a, const ConvexHull& other, const Transform& T_world_b) const;

  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace sgbot
