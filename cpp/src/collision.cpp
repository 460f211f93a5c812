#include "sgbot/collision.hpp"

extern "C" {
#include <libqhull_r/qhull_ra.h>
}

#include <fcl/geometry/shape/convex.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>

#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <unordered_map>

namespace sgbot {

struct ConvexHull::Impl {
  Points3 vertices;
  std::vector<std::int32_t> triangles;
  double volume = 0.0;
  std::shared_ptr<fcl::Convexd> shape;
};

namespace {

// Runs qhull ("Qt": triangulated facets) and returns hull vertices and outward triangles. qhull reports
// errors by text on a FILE*; we capture that text for the exception instead of letting it reach stderr.
void run_qhull(const PointsView& points, Points3& vertices, std::vector<std::int32_t>& triangles) {
  std::vector<coordT> coords(points.data(), points.data() + points.rows() * 3);
  char* err_text = nullptr;
  std::size_t err_size = 0;
  FILE* err = open_memstream(&err_text, &err_size);
  qhT qh_storage;
  qhT* qh = &qh_storage;
  qh_zero(qh, err);
  char options[] = "qhull Qt";
  const int code =
      qh_new_qhull(qh, 3, static_cast<int>(points.rows()), coords.data(), False, options, nullptr, err);
  std::string message;
  if (code == 0) {
    std::unordered_map<int, std::int32_t> vertex_of_point;
    std::vector<Eigen::Vector3d> verts;
    facetT* facet;
    FORALLfacets {
      if (facet->upperdelaunay) continue;
      std::int32_t tri[3];
      int k = 0;
      vertexT *vertex, **vertexp;
      FOREACHvertex_(facet->vertices) {
        if (k == 3) break;
        const int pid = qh_pointid(qh, vertex->point);
        auto [it, inserted] = vertex_of_point.emplace(pid, static_cast<std::int32_t>(verts.size()));
        if (inserted) verts.emplace_back(points.row(pid).transpose());
        tri[k++] = it->second;
      }
      if (k != 3) continue;
      // Orient counter-clockwise seen from outside: the triangle normal must agree with the facet's.
      const Eigen::Vector3d a = verts[static_cast<std::size_t>(tri[0])],
                            b = verts[static_cast<std::size_t>(tri[1])],
                            c = verts[static_cast<std::size_t>(tri[2])];
      const Eigen::Vector3d facet_normal(facet->normal[0], facet->normal[1], facet->normal[2]);
      if ((b - a).cross(c - a).dot(facet_normal) < 0.0) std::swap(tri[1], tri[2]);
      triangles.insert(triangles.end(), tri, tri + 3);
    }
    vertices.resize(static_cast<Index>(verts.size()), 3);
    for (std::size_t i = 0; i < verts.size(); ++i) vertices.row(static_cast<Index>(i)) = verts[i].transpose();
  }
  qh_freeqhull(qh, !qh_ALL);
  int curlong = 0, totlong = 0;
  qh_memfreeshort(qh, &curlong, &totlong);
  std::fclose(err);
  if (err_text) {
    message.assign(err_text, err_size);
    std::free(err_text);
  }
  if (code != 0) {
    const std::size_t cut = message.find('\n', message.find_first_not_of(" \n"));
    throw std::invalid_argument(
        "points must span a volume (at least 4 points, not all coplanar or collinear); qhull: " +
        (cut == std::string::npos ? message : message.substr(0, cut)));
  }
}

fcl::Transform3d to_fcl(const Transform& T) {
  fcl::Transform3d tf = fcl::Transform3d::Identity();
  tf.linear() = T.topLeftCorner<3, 3>();
  tf.translation() = T.topRightCorner<3, 1>();
  return tf;
}

}  // namespace

ConvexHull::ConvexHull(const PointsView& points) : impl_(std::make_unique<Impl>()) {
  if (points.rows() < 4)
    throw std::invalid_argument("points must hold at least 4 points for a convex hull, got " +
                                std::to_string(points.rows()));
  require_finite(points, "points");
  run_qhull(points, impl_->vertices, impl_->triangles);
  const std::size_t num_tri = impl_->triangles.size() / 3;
  auto verts = std::make_shared<std::vector<fcl::Vector3d>>();
  verts->reserve(static_cast<std::size_t>(impl_->vertices.rows()));
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (Index i = 0; i < impl_->vertices.rows(); ++i) {
    verts->emplace_back(impl_->vertices.row(i).transpose());
    centre += verts->back();
  }
  centre /= static_cast<double>(verts->size());
  auto faces = std::make_shared<std::vector<int>>();
  faces->reserve(num_tri * 4);
  double volume = 0.0;
  for (std::size_t f = 0; f < num_tri; ++f) {
    const auto* t = &impl_->triangles[f * 3];
    faces->insert(faces->end(), {3, t[0], t[1], t[2]});
    const Eigen::Vector3d a = (*verts)[static_cast<std::size_t>(t[0])] - centre,
                          b = (*verts)[static_cast<std::size_t>(t[1])] - centre,
                          c = (*verts)[static_cast<std::size_t>(t[2])] - centre;
    volume += a.dot(b.cross(c)) / 6.0;
  }
  impl_->volume = volume;
  impl_->shape = std::make_shared<fcl::Convexd>(verts, static_cast<int>(num_tri), faces);
  impl_->shape->computeLocalAABB();
}

ConvexHull::~ConvexHull() = default;
ConvexHull::ConvexHull(ConvexHull&&) noexcept = default;
ConvexHull& ConvexHull::operator=(ConvexHull&&) noexcept = default;

const Points3& ConvexHull::vertices() const {
  return impl_->vertices;
}
const std::vector<std::int32_t>& ConvexHull::triangles() const {
  return impl_->triangles;
}
double ConvexHull::volume() const {
  return impl_->volume;
}

bool ConvexHull::collide(const Transform& T_world_a, const ConvexHull& other,
                         const Transform& T_world_b) const {
  fcl::CollisionRequestd request;
  fcl::CollisionResultd result;
  fcl::collide(impl_->shape.get(), to_fcl(T_world_a), other.impl_->shape.get(), to_fcl(T_world_b), request,
               result);
  return result.isCollision();
}

double ConvexHull::distance(const Transform& T_world_a, const ConvexHull& other,
                            const Transform& T_world_b) const {
  fcl::DistanceRequestd request;
  fcl::DistanceResultd result;
  fcl::distance(impl_->shape.get(), to_fcl(T_world_a), other.impl_->shape.get(), to_fcl(T_world_b), request,
                result);
  // FCL 0.7 reports -1 for intersecting shapes.
  return result.min_distance < 0.0 ? 0.0 : result.min_distance;
}

}  // namespace sgbot
