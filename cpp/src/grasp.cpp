#include "sgbot/grasp.hpp"

#include "sgbot/kdtree.hpp"
#include "sgbot/parallel.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>

namespace sgbot {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDegree = M_PI / 180.0;

void require(bool ok, const std::string& message) {
  if (!ok) throw std::invalid_argument(message);
}

// A uniform grid of cells over a fixed cloud, each cell's points contiguous (counting sort). A box query
// visits the cells meeting a world-axis-aligned box; the caller tests the points exactly. Measured
// against a KD-tree radius query around each gripper box: the gripper's boxes are long and thin, a
// sphere around one holds many points the box does not, and the grid visits only the box's cells.
class CellGrid {
 public:
  CellGrid(const Points3& points, double cell) : points_(&points), cell_(cell), inv_cell_(1.0 / cell) {
    const Index n = points.rows();
    if (n == 0) return;
    lo_ = points.colwise().minCoeff().transpose();
    const Eigen::Vector3d hi = points.colwise().maxCoeff().transpose();
    for (int d = 0; d < 3; ++d) dims_[d] = static_cast<Index>(std::floor((hi[d] - lo_[d]) * inv_cell_)) + 1;
    // Cap the cell count (a cloud spread over a large room): grow the cells instead.
    while (dims_[0] * dims_[1] * dims_[2] > (Index{1} << 22)) {
      cell_ *= 1.5;
      inv_cell_ = 1.0 / cell_;
      for (int d = 0; d < 3; ++d) dims_[d] = static_cast<Index>(std::floor((hi[d] - lo_[d]) * inv_cell_)) + 1;
    }
    const Index cells = dims_[0] * dims_[1] * dims_[2];
    start_.assign(static_cast<std::size_t>(cells) + 1, 0);
    std::vector<Index> cell_of(static_cast<std::size_t>(n));
    for (Index i = 0; i < n; ++i) {
      Index c = 0, stride = 1;
      for (int d = 0; d < 3; ++d) {
        c += coord(points(i, d), d) * stride;
        stride *= dims_[d];
      }
      cell_of[static_cast<std::size_t>(i)] = c;
      ++start_[static_cast<std::size_t>(c) + 1];
    }
    for (Index c = 0; c < cells; ++c)
      start_[static_cast<std::size_t>(c) + 1] += start_[static_cast<std::size_t>(c)];
    order_.resize(static_cast<std::size_t>(n));
    std::vector<Index> fill(start_.begin(), start_.end() - 1);
    for (Index i = 0; i < n; ++i)
      order_[static_cast<std::size_t>(
          fill[static_cast<std::size_t>(cell_of[static_cast<std::size_t>(i)])]++)] = i;
  }

  /// Calls visit(index) for every point in the cells meeting [lo, hi] until it returns true; returns
  /// whether it did.
  template <class Visit>
  bool visit(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, Visit&& visit) const {
    if (order_.empty()) return false;
    Index first[3], last[3];
    for (int d = 0; d < 3; ++d) {
      if (hi[d] < lo_[d] || lo[d] > lo_[d] + cell_ * static_cast<double>(dims_[d])) return false;
      first[d] = coord(lo[d], d);
      last[d] = coord(hi[d], d);
    }
    for (Index k = first[2]; k <= last[2]; ++k)
      for (Index j = first[1]; j <= last[1]; ++j) {
        const Index row = (k * dims_[1] + j) * dims_[0];
        const Index begin = start_[static_cast<std::size_t>(row + first[0])];
        const Index end = start_[static_cast<std::size_t>(row + last[0]) + 1];
        for (Index s = begin; s < end; ++s)
          if (visit(order_[static_cast<std::size_t>(s)])) return true;
      }
    return false;
  }

  const Points3& points() const { return *points_; }

 private:
  Index coord(double v, int d) const {
    const double g = std::floor((v - lo_[d]) * inv_cell_);
    if (!(g > 0.0)) return 0;
    const Index c = static_cast<Index>(g);
    return c >= dims_[d] ? dims_[d] - 1 : c;
  }

  const Points3* points_;
  double cell_, inv_cell_;
  Eigen::Vector3d lo_ = Eigen::Vector3d::Zero();
  Index dims_[3] = {0, 0, 0};
  std::vector<Index> start_;
  std::vector<Index> order_;
};

// A box of the gripper placed at a pose: the world-axis-aligned bounds of its cells query, and the
// exact test in the TCP frame.
struct PlacedBox {
  Eigen::Vector3d lo, hi;              // TCP frame
  Eigen::Vector3d world_lo, world_hi;  // world AABB
};

PlacedBox place(const GripperBox& box, const Eigen::Matrix3d& R, const Eigen::Vector3d& t, double inflate) {
  PlacedBox p{box.lo, box.hi, {}, {}};
  const Eigen::Vector3d centre = R * (0.5 * (box.lo + box.hi)) + t;
  const Eigen::Vector3d half = R.cwiseAbs() * (0.5 * (box.hi - box.lo)) + Eigen::Vector3d::Constant(inflate);
  p.world_lo = centre - half;
  p.world_hi = centre + half;
  return p;
}

bool inside(const Eigen::Vector3d& q, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  return (q.array() >= lo.array()).all() && (q.array() <= hi.array()).all();
}

double box_distance(const Eigen::Vector3d& q, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  return (lo - q).cwiseMax(q - hi).cwiseMax(0.0).norm();
}

}  // namespace

void GripperModel::check() const {
  require(!boxes.empty(), "gripper.boxes must hold at least one box");
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    const auto& b = boxes[i];
    require(b.lo.allFinite() && b.hi.allFinite() && (b.hi.array() > b.lo.array()).all(),
            "gripper.boxes[" + std::to_string(i) + "] must have finite lo < hi on every axis");
    require(b.finger >= -1 && b.finger <= 1,
            "gripper.boxes[" + std::to_string(i) + "].finger must be -1, 0 or 1");
  }
  require(opening > 0.0 && std::isfinite(opening), "gripper.opening must be a finite width > 0 (metres)");
  require(pad_half_width > 0.0 && std::isfinite(pad_half_width), "gripper.pad_half_width must be > 0");
  require(std::isfinite(pad_z_min) && std::isfinite(pad_z_max) && pad_z_max > pad_z_min,
          "gripper.pad_z_min must be below gripper.pad_z_max");
}

void GraspOptions::check() const {
  require(std::isfinite(table_height), "table_height must be finite (metres)");
  require(table_clearance >= 0.0 && std::isfinite(table_clearance), "table_clearance must be >= 0");
  require(approach_distance >= 0.0 && std::isfinite(approach_distance), "approach_distance must be >= 0");
  require(friction_cone_deg > 0.0 && friction_cone_deg <= 90.0, "friction_cone_deg must be in (0, 90]");
  require(min_width >= 0.0 && std::isfinite(min_width), "min_width must be >= 0 (metres)");
  require(width_margin >= 0.0 && std::isfinite(width_margin), "width_margin must be >= 0 (metres)");
  require(min_contact_points >= 1, "min_contact_points must be >= 1");
  require(contact_patch > 0.0 && std::isfinite(contact_patch), "contact_patch must be > 0 (metres)");
  require(std::isfinite(preshape_margin), "preshape_margin must be finite (metres)");
  require(surface_noise >= 0.0 && std::isfinite(surface_noise), "surface_noise must be >= 0 (metres)");
  require(closing_tolerance >= 0.0 && std::isfinite(closing_tolerance), "closing_tolerance must be >= 0");
  require(preferred_approach.allFinite() && std::abs(preferred_approach.norm() - 1.0) < 1e-6,
          "preferred_approach must be a unit vector");
  require(clearance_cap > 0.0 && std::isfinite(clearance_cap), "clearance_cap must be > 0 (metres)");
  for (double w : {weight_antipodal, weight_width, weight_approach, weight_clearance})
    require(w >= 0.0 && std::isfinite(w), "score weights must be finite and >= 0");
  require(weight_antipodal + weight_width + weight_approach + weight_clearance > 0.0,
          "at least one score weight must be > 0");
}

void AntipodalOptions::check() const {
  require(samples >= 0, "samples must be >= 0");
  require(min_width >= 0.0 && max_width > min_width && std::isfinite(max_width),
          "widths must satisfy 0 <= min_width < max_width (metres)");
  require(friction_cone_deg > 0.0 && friction_cone_deg <= 90.0, "friction_cone_deg must be in (0, 90]");
  require(line_radius > 0.0 && std::isfinite(line_radius), "line_radius must be > 0 (metres)");
}

Points3 estimate_normals(const PointsView& points, int k, int num_threads) {
  require(k >= 3, "k must be >= 3, got " + std::to_string(k));
  require(points.rows() >= 3,
          "points must hold at least 3 points for normals, got " + std::to_string(points.rows()));
  const KDTree tree(points);
  const int kk = static_cast<int>(std::min<Index>(k, points.rows()));
  std::vector<double> distances;
  std::vector<Index> indices;
  tree.query(points, kk, kInf, num_threads, distances, indices);
  Points3 normals(points.rows(), 3);
  parallel_for(static_cast<std::size_t>(points.rows()), num_threads, [&](std::size_t i) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int j = 0; j < kk; ++j)
      mean += points.row(indices[i * static_cast<std::size_t>(kk) + static_cast<std::size_t>(j)]).transpose();
    mean /= kk;
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int j = 0; j < kk; ++j) {
      const Eigen::Vector3d d =
          points.row(indices[i * static_cast<std::size_t>(kk) + static_cast<std::size_t>(j)]).transpose() -
          mean;
      cov += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
    eig.computeDirect(cov);
    normals.row(static_cast<Index>(i)) = eig.eigenvectors().col(0).normalized().transpose();
  });
  return normals;
}

std::vector<std::array<Index, 2>> sample_antipodal_pairs(const PointsView& points, const Points3& normals,
                                                         const AntipodalOptions& options) {
  options.check();
  require(normals.rows() == points.rows(), "normals must have one row per point");
  const Index n = points.rows();
  if (n == 0 || options.samples == 0) return {};
  // Draw the seeds first, on one thread, so that the pairs do not depend on num_threads.
  std::mt19937 rng(options.seed);
  std::uniform_int_distribution<Index> pick(0, n - 1);
  std::vector<Index> seeds(static_cast<std::size_t>(options.samples));
  for (auto& s : seeds) s = pick(rng);
  const double cos_cone = std::cos(options.friction_cone_deg * kDegree);
  std::vector<std::array<Index, 2>> found(seeds.size() * 2, {-1, -1});
  parallel_for(seeds.size(), options.num_threads, [&](std::size_t s) {
    const Index i = seeds[s];
    const Eigen::Vector3d p = points.row(i).transpose(), n_i = normals.row(i).transpose();
    for (int sign = 0; sign < 2; ++sign) {
      const Eigen::Vector3d d = sign == 0 ? n_i : Eigen::Vector3d(-n_i);
      double best_t = -1.0;
      Index best = -1;
      // Brute force over the object's points: a few thousand points times a few hundred seeds is a
      // millisecond, less than building any index.
      for (Index j = 0; j < n; ++j) {
        const Eigen::Vector3d v = points.row(j).transpose() - p;
        const double t = v.dot(d);
        if (t < options.min_width || t > options.max_width || t <= best_t) continue;
        if ((v - t * d).squaredNorm() > options.line_radius * options.line_radius) continue;
        const Eigen::Vector3d line = v / v.norm();
        if (std::abs(line.dot(n_i)) < cos_cone) continue;
        if (std::abs(line.dot(normals.row(j).transpose())) < cos_cone) continue;
        best_t = t;
        best = j;
      }
      if (best >= 0) found[s * 2 + static_cast<std::size_t>(sign)] = {i, best};
    }
  });
  std::vector<std::array<Index, 2>> pairs;
  for (const auto& f : found)
    if (f[0] >= 0) pairs.push_back(f);
  return pairs;
}

struct GraspScene::Impl {
  Points3 object, normals, obstacles;
  GripperModel gripper;
  std::unique_ptr<CellGrid> object_grid, obstacle_grid;

  // Object points between the pads at pose (R, t): their TCP-frame coordinates and indices. Returns
  // false when an obstacle point lies there.
  bool closing_region(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, std::vector<Eigen::Vector3d>& local,
                      std::vector<Index>& ids) const {
    GripperBox region;
    region.lo = Eigen::Vector3d(-gripper.pad_half_width, -0.5 * gripper.opening, gripper.pad_z_min);
    region.hi = Eigen::Vector3d(gripper.pad_half_width, 0.5 * gripper.opening, gripper.pad_z_max);
    const PlacedBox box = place(region, R, t, 0.0);
    local.clear();
    ids.clear();
    object_grid->visit(box.world_lo, box.world_hi, [&](Index i) {
      const Eigen::Vector3d q = R.transpose() * (object.row(i).transpose() - t);
      if (inside(q, box.lo, box.hi)) {
        local.push_back(q);
        ids.push_back(i);
      }
      return false;
    });
    return !obstacle_grid->visit(box.world_lo, box.world_hi, [&](Index i) {
      return inside(R.transpose() * (obstacles.row(i).transpose() - t), box.lo, box.hi);
    });
  }

  // |cos| between a contact's normal and the closing axis.
  // |cos| between a contact's normal and the closing axis: of its surface normals, and of the outline
  // seen along the approach (the surface's when the outline cannot be fitted).
  struct ContactCosines {
    double surface = 0.0, outline = 0.0;
  };
  ContactCosines contact_cosines(const std::vector<Eigen::Vector3d>& local, const std::vector<Index>& ids,
                                 bool positive, double extreme, const Eigen::Matrix3d& R,
                                 const GraspOptions& options) const {
    const Eigen::Vector3d y = R.col(1);
    Eigen::Vector3d n_sum = Eigen::Vector3d::Zero();
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    int count = 0;
    std::vector<double> each;  // every patch point's own cosine
    for (std::size_t k = 0; k < local.size(); ++k) {
      const double gap = positive ? extreme - local[k].y() : local[k].y() - extreme;
      if (gap > options.contact_patch) continue;
      Eigen::Vector3d n = normals.row(ids[k]).transpose();
      if (options.oriented_normals)
        n = positive ? n : Eigen::Vector3d(-n);  // facing its finger is +cos
      else if (n.dot(y) < 0.0)
        n = -n;
      n_sum += n;
      each.push_back(n.dot(y));
      sx += local[k].x();
      sy += local[k].y();
      sxx += local[k].x() * local[k].x();
      sxy += local[k].x() * local[k].y();
      ++count;
    }
    ContactCosines c;
    const double norm = n_sum.norm();
    const double mean = norm > 0.0 ? std::max(0.0, n_sum.dot(y)) / norm : 0.0;
    c.surface = mean;
    if (options.oriented_normals || options.strict_contacts) {
      // At a solid's edge (a box's, a can's top) the patch holds two faces whose mean normal may lie
      // along the closing line although neither face does: the median of the points' own cosines
      // must pass too (most of a face's patch faces its finger, however much of an edge's top it
      // takes in). Thin walls and handles (unoriented normals) have no such faces, and noisier normals.
      const auto middle = each.begin() + static_cast<std::ptrdiff_t>(each.size() / 2);
      std::nth_element(each.begin(), middle, each.end());
      c.surface = std::min(mean, std::max(0.0, *middle));
    }
    c.outline = c.surface;
    // The outline seen along the approach: a line y = a x + b through the contact patch; its normal in
    // the gripper's xy plane makes cos = 1 / sqrt(1 + a^2) with the closing axis.
    const double var_x = sxx / count - (sx / count) * (sx / count);
    if (var_x > 1e-6) {
      const double a = (sxy / count - (sx / count) * (sy / count)) / var_x;
      c.outline = 1.0 / std::sqrt(1.0 + a * a);
    }
    return c;
  }

  GraspEvaluation evaluate(const Transform& pose, const GraspOptions& o) const;
  std::vector<GripperBox> swept(double width, double approach, double tolerance, double opening) const;
  double clearance(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, double opening, double touch_width,
                   double cap) const;
  GraspVerdict collides(const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
                        const std::vector<GripperBox>& boxes, double width, const GraspOptions& o) const;
};

std::vector<GripperBox> GraspScene::Impl::swept(double width, double approach, double tolerance,
                                                double opening) const {
  std::vector<GripperBox> out;
  out.reserve(gripper.boxes.size() * 2);
  const double inward = 0.5 * (gripper.opening - opening);  // a pre-shaped hand's fingers moved in
  const double travel = std::max(0.0, 0.5 * (opening - width) - tolerance);
  for (GripperBox b : gripper.boxes) {
    if (b.finger != 0) {
      b.lo.y() -= b.finger * inward;
      b.hi.y() -= b.finger * inward;
    }
    GripperBox along = b;  // the open box and its approach from the pre-grasp
    along.lo.z() -= approach;
    out.push_back(along);
    if (b.finger != 0) {  // the finger's travel from open to closed
      GripperBox closing = b;
      if (b.finger > 0)
        closing.lo.y() -= travel;
      else
        closing.hi.y() += travel;
      out.push_back(closing);
    }
  }
  return out;
}

GraspVerdict GraspScene::Impl::collides(const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
                                        const std::vector<GripperBox>& boxes, double width,
                                        const GraspOptions& o) const {
  const double floor_z = o.table_height + o.table_clearance;
  for (const GripperBox& b : boxes)
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d corner(c & 1 ? b.hi.x() : b.lo.x(), c & 2 ? b.hi.y() : b.lo.y(),
                                   c & 4 ? b.hi.z() : b.lo.z());
      if ((R * corner + t).z() < floor_z) return GraspVerdict::table;
    }
  // The grasped points: between the pads and no farther out than the contacts.
  const double half_width = 0.5 * width + 1e-9;
  auto grasped = [&](const Eigen::Vector3d& q) {
    return std::abs(q.x()) <= gripper.pad_half_width && q.z() >= gripper.pad_z_min &&
           q.z() <= gripper.pad_z_max && std::abs(q.y()) <= half_width;
  };
  for (const GripperBox& b : boxes) {
    const PlacedBox placed = place(b, R, t, 0.0);
    if (object_grid->visit(placed.world_lo, placed.world_hi, [&](Index i) {
          const Eigen::Vector3d q = R.transpose() * (object.row(i).transpose() - t);
          return inside(q, b.lo, b.hi) && !grasped(q);
        }))
      return GraspVerdict::object;
  }
  for (const GripperBox& b : boxes) {
    const PlacedBox placed = place(b, R, t, 0.0);
    if (obstacle_grid->visit(placed.world_lo, placed.world_hi, [&](Index i) {
          return inside(R.transpose() * (obstacles.row(i).transpose() - t), b.lo, b.hi);
        }))
      return GraspVerdict::obstacle;
  }
  return GraspVerdict::ok;
}

double GraspScene::Impl::clearance(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, double opening,
                                   double touch_width, double cap) const {
  // The nearest point to the open hand at the grasp that is not grasped, capped at `cap`.
  const double half_width = 0.5 * touch_width + 1e-9;
  auto grasped = [&](const Eigen::Vector3d& q) {
    return std::abs(q.x()) <= gripper.pad_half_width && q.z() >= gripper.pad_z_min &&
           q.z() <= gripper.pad_z_max && std::abs(q.y()) <= half_width;
  };
  double nearest = cap;
  for (GripperBox b : gripper.boxes) {
    if (b.finger != 0) {
      b.lo.y() -= b.finger * 0.5 * (gripper.opening - opening);
      b.hi.y() -= b.finger * 0.5 * (gripper.opening - opening);
    }
    const PlacedBox placed = place(b, R, t, nearest);
    object_grid->visit(placed.world_lo, placed.world_hi, [&](Index i) {
      const Eigen::Vector3d q = R.transpose() * (object.row(i).transpose() - t);
      if (!grasped(q)) nearest = std::min(nearest, box_distance(q, b.lo, b.hi));
      return false;
    });
    obstacle_grid->visit(placed.world_lo, placed.world_hi, [&](Index i) {
      nearest =
          std::min(nearest, box_distance(R.transpose() * (obstacles.row(i).transpose() - t), b.lo, b.hi));
      return false;
    });
  }
  return nearest;
}

GraspEvaluation GraspScene::Impl::evaluate(const Transform& pose, const GraspOptions& o) const {
  GraspEvaluation e;
  e.pose = pose;
  Eigen::Matrix3d R = pose.topLeftCorner<3, 3>();
  Eigen::Vector3d t = pose.topRightCorner<3, 1>();
  std::vector<Eigen::Vector3d> local;
  std::vector<Index> ids;
  auto gather = [&]() -> bool {
    if (!closing_region(R, t, local, ids)) {
      e.verdict = GraspVerdict::neighbour_between;
      return false;
    }
    e.contact_points = static_cast<int>(local.size());
    if (e.contact_points < o.min_contact_points) {
      e.verdict = GraspVerdict::no_contact;
      return false;
    }
    return true;
  };
  if (!gather()) return e;
  auto extremes = [&]() {
    double lo = kInf, hi = -kInf;
    for (const auto& q : local) {
      lo = std::min(lo, q.y());
      hi = std::max(hi, q.y());
    }
    return std::pair<double, double>(lo, hi);
  };
  // The surfaces under noise: the extremes of noisy points lie 2-3 sigma out (the largest of some tens
  // of samples); 1.5 sigma in from them keeps the width at or a little above the true one, so an
  // object too wide for the hand is never let through. (A median of the outermost points is pulled
  // in by a top face that reaches the edge, and understated a can's width by 1 cm.)
  auto surfaces = [&](double lo, double hi) {
    const double in = 1.5 * o.surface_noise;
    if (hi - lo <= 2.0 * in) return std::pair<double, double>(0.5 * (lo + hi), 0.5 * (lo + hi));
    return std::pair<double, double>(lo + in, hi - in);
  };
  double y_lo = 0.0, y_hi = 0.0, s_lo = 0.0, s_hi = 0.0;
  std::tie(y_lo, y_hi) = extremes();
  std::tie(s_lo, s_hi) = surfaces(y_lo, y_hi);
  // The Panda's fingers are coupled: centre the TCP between the contacts and look again, until the
  // points between the pads (which the shift may change at their ends) are centred.
  for (int step = 0; o.recentre && step < 4 && std::abs(s_lo + s_hi) > 1e-9; ++step) {
    t += R.col(1) * (0.5 * (s_lo + s_hi));
    e.pose.topRightCorner<3, 1>() = t;
    if (!gather()) return e;
    std::tie(y_lo, y_hi) = extremes();
    std::tie(s_lo, s_hi) = surfaces(y_lo, y_hi);
  }
  if (o.recentre && std::abs(s_lo + s_hi) > 1e-6) {
    e.verdict = GraspVerdict::no_contact;  // no centred hold (the points come and go at the pads' ends)
    return e;
  }
  e.width = s_hi - s_lo;
  // The fingers may touch every point out to the extremes: the collision checks use that span.
  const double touch_width = 2.0 * std::max(y_hi, -y_lo);
  e.touch_width = touch_width;
  if (e.width > gripper.opening - o.width_margin) {
    e.verdict = GraspVerdict::too_wide;
    return e;
  }
  if (e.width < o.min_width) {
    e.verdict = GraspVerdict::too_narrow;
    return e;
  }
  const ContactCosines pos = contact_cosines(local, ids, true, y_hi, R, o);
  const ContactCosines neg = contact_cosines(local, ids, false, y_lo, R, o);
  if (o.silhouette_normals) {
    e.antipodal = std::min(pos.outline, neg.outline);
    // A solid seen from one side: its far contact may be only an outline, the near one must also be
    // a surface facing its finger (a dome's or a sloped wall's is not).
    if (o.oriented_normals) e.antipodal = std::min(e.antipodal, std::max(pos.surface, neg.surface));
  } else {
    e.antipodal = std::min(pos.surface, neg.surface);
  }
  const double cos_cone = std::cos(o.friction_cone_deg * kDegree);
  if (e.antipodal < cos_cone) {
    e.verdict = GraspVerdict::not_antipodal;
    return e;
  }
  for (const auto& q : local) {
    if (q.y() == y_hi) e.contact_pos = R * Eigen::Vector3d(q.x(), s_hi, q.z()) + t;
    if (q.y() == y_lo) e.contact_neg = R * Eigen::Vector3d(q.x(), s_lo, q.z()) + t;
  }
  e.opening = gripper.opening;
  std::vector<GripperBox> boxes = swept(touch_width, o.approach_distance, o.closing_tolerance, e.opening);
  GraspVerdict hit = collides(R, t, boxes, touch_width, o);
  const double preshaped = std::min(gripper.opening, touch_width + o.preshape_margin);
  if (hit != GraspVerdict::ok && o.preshape_margin > 0.0 && preshaped < gripper.opening) {
    e.opening = preshaped;
    boxes = swept(touch_width, o.approach_distance, o.closing_tolerance, e.opening);
    hit = collides(R, t, boxes, touch_width, o);
  }
  if (hit != GraspVerdict::ok) {
    e.verdict = hit;
    return e;
  }
  e.clearance = clearance(R, t, e.opening, touch_width, o.clearance_cap);
  const double antipodal_score = (e.antipodal - cos_cone) / std::max(1e-9, 1.0 - cos_cone);
  const double usable = gripper.opening - o.width_margin;
  const double width_score = std::clamp((usable - e.width) / usable, 0.0, 1.0);
  const double approach_score = 0.5 * (1.0 + R.col(2).dot(o.preferred_approach));
  const double clearance_score = e.clearance / o.clearance_cap;
  const double total = o.weight_antipodal + o.weight_width + o.weight_approach + o.weight_clearance;
  e.score = std::clamp((o.weight_antipodal * antipodal_score + o.weight_width * width_score +
                        o.weight_approach * approach_score + o.weight_clearance * clearance_score) /
                           total,
                       0.0, 1.0);
  e.verdict = GraspVerdict::ok;
  return e;
}

GraspScene::GraspScene(const PointsView& object, const Points3& normals, const PointsView& obstacles,
                       GripperModel gripper, double cell_size)
    : impl_(std::make_unique<Impl>()) {
  gripper.check();
  require(normals.rows() == object.rows(), "normals must have one row per object point");
  require(cell_size > 0.0 && std::isfinite(cell_size), "cell_size must be > 0 (metres)");
  require_finite(object, "points");
  require_finite(obstacles, "obstacles");
  impl_->object = object;
  impl_->normals = normals;
  impl_->obstacles = obstacles;
  impl_->gripper = std::move(gripper);
  impl_->object_grid = std::make_unique<CellGrid>(impl_->object, cell_size);
  impl_->obstacle_grid = std::make_unique<CellGrid>(impl_->obstacles, cell_size);
}

GraspScene::~GraspScene() = default;
GraspScene::GraspScene(GraspScene&&) noexcept = default;
GraspScene& GraspScene::operator=(GraspScene&&) noexcept = default;

const GripperModel& GraspScene::gripper() const {
  return impl_->gripper;
}

GraspEvaluation GraspScene::evaluate(const Transform& pose, const GraspOptions& options) const {
  options.check();
  return impl_->evaluate(pose, options);
}

std::vector<GraspEvaluation> GraspScene::evaluate(const std::vector<Transform>& poses,
                                                  const GraspOptions& options) const {
  options.check();
  std::vector<GraspEvaluation> out(poses.size());
  parallel_for(poses.size(), options.num_threads,
               [&](std::size_t i) { out[i] = impl_->evaluate(poses[i], options); });
  return out;
}

std::vector<GripperBox> GraspScene::swept_boxes(double width, double approach_distance,
                                                double closing_tolerance, double opening) const {
  return impl_->swept(width, approach_distance, closing_tolerance, opening);
}

}  // namespace sgbot
