// Grasp candidates: normals, antipodal pairs, and the gripper-pose check against the clouds and the table.
#include "convert.hpp"

#include "sgbot/grasp.hpp"

#include <string>
#include <vector>

namespace sgbot::bind {

namespace {

// (K, 4, 4) float64 rigid poses.
std::vector<Transform> poses_arg(const py::array& a, const char* name) {
  require_dtype<double>(a, name, "float64");
  if (a.ndim() != 3 || a.shape(1) != 4 || a.shape(2) != 4)
    throw py::value_error(std::string(name) + " must have shape (K, 4, 4), got " + shape_str(a));
  const auto r = a.unchecked<double, 3>();
  std::vector<Transform> out(static_cast<std::size_t>(a.shape(0)));
  for (py::ssize_t k = 0; k < a.shape(0); ++k) {
    Transform& T = out[static_cast<std::size_t>(k)];
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) T(i, j) = r(k, i, j);
    require_rigid(T, (std::string(name) + "[" + std::to_string(k) + "]").c_str());
  }
  return out;
}

// Boxes as (B, 6) [lo_x, lo_y, lo_z, hi_x, hi_y, hi_z] and (B,) int32 finger signs.
std::vector<GripperBox> boxes_arg(const py::array& boxes, const py::array& fingers) {
  require_dtype<double>(boxes, "boxes", "float64");
  require_dtype<std::int32_t>(fingers, "fingers", "int32");
  if (boxes.ndim() != 2 || boxes.shape(1) != 6)
    throw py::value_error("boxes must have shape (B, 6), got " + shape_str(boxes));
  if (fingers.ndim() != 1 || fingers.shape(0) != boxes.shape(0))
    throw py::value_error("fingers must have shape (B,) with B = len(boxes), got " + shape_str(fingers));
  const auto b = boxes.unchecked<double, 2>();
  const auto f = fingers.unchecked<std::int32_t, 1>();
  std::vector<GripperBox> out(static_cast<std::size_t>(boxes.shape(0)));
  for (py::ssize_t i = 0; i < boxes.shape(0); ++i) {
    GripperBox& g = out[static_cast<std::size_t>(i)];
    g.lo = Eigen::Vector3d(b(i, 0), b(i, 1), b(i, 2));
    g.hi = Eigen::Vector3d(b(i, 3), b(i, 4), b(i, 5));
    g.finger = f(i);
  }
  return out;
}

py::tuple boxes_to_numpy(const std::vector<GripperBox>& boxes) {
  std::vector<double> flat;
  std::vector<std::int32_t> fingers;
  for (const auto& b : boxes) {
    flat.insert(flat.end(), {b.lo.x(), b.lo.y(), b.lo.z(), b.hi.x(), b.hi.y(), b.hi.z()});
    fingers.push_back(b.finger);
  }
  const auto n = static_cast<py::ssize_t>(boxes.size());
  return py::make_tuple(to_numpy(std::move(flat), {n, 6}), to_numpy(std::move(fingers), {n}));
}

py::dict evaluations_to_numpy(const std::vector<GraspEvaluation>& evals) {
  const auto k = static_cast<py::ssize_t>(evals.size());
  std::vector<std::uint8_t> verdict;
  std::vector<double> poses, width, antipodal, clearance, score, pos, neg, opening, touch;
  std::vector<std::int32_t> count;
  for (const auto& e : evals) {
    verdict.push_back(static_cast<std::uint8_t>(e.verdict));
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) poses.push_back(e.pose(i, j));
    width.push_back(e.width);
    antipodal.push_back(e.antipodal);
    clearance.push_back(e.clearance);
    score.push_back(e.score);
    pos.insert(pos.end(), e.contact_pos.data(), e.contact_pos.data() + 3);
    neg.insert(neg.end(), e.contact_neg.data(), e.contact_neg.data() + 3);
    count.push_back(e.contact_points);
    opening.push_back(e.opening);
    touch.push_back(e.touch_width);
  }
  py::dict d;
  d["verdict"] = to_numpy(std::move(verdict), {k});
  d["pose"] = to_numpy(std::move(poses), {k, 4, 4});
  d["width"] = to_numpy(std::move(width), {k});
  d["antipodal"] = to_numpy(std::move(antipodal), {k});
  d["clearance"] = to_numpy(std::move(clearance), {k});
  d["score"] = to_numpy(std::move(score), {k});
  d["contact_pos"] = to_numpy(std::move(pos), {k, 3});
  d["contact_neg"] = to_numpy(std::move(neg), {k, 3});
  d["contact_points"] = to_numpy(std::move(count), {k});
  d["opening"] = to_numpy(std::move(opening), {k});
  d["touch_width"] = to_numpy(std::move(touch), {k});
  return d;
}

Eigen::Vector3d vector_arg(const py::array& a, const char* name) {
  require_dtype<double>(a, name, "float64");
  if (a.ndim() != 1 || a.shape(0) != 3)
    throw py::value_error(std::string(name) + " must have shape (3,), got " + shape_str(a));
  const auto r = a.unchecked<double, 1>();
  return Eigen::Vector3d(r(0), r(1), r(2));
}

}  // namespace

void bind_grasp(py::module_& m) {
  m.def(
      "_estimate_normals",
      [](const py::array& points, int k, int num_threads) {
        const PointsView p = points_arg(points, "points");
        Points3 normals;
        {
          py::gil_scoped_release release;
          normals = estimate_normals(p, k, num_threads);
        }
        return to_numpy(std::move(normals));
      },
      py::arg("points"), py::arg("k"), py::arg("num_threads"));

  py::class_<AntipodalOptions>(m, "_AntipodalOptions")
      .def(py::init<>())
      .def_readwrite("samples", &AntipodalOptions::samples)
      .def_readwrite("min_width", &AntipodalOptions::min_width)
      .def_readwrite("max_width", &AntipodalOptions::max_width)
      .def_readwrite("friction_cone_deg", &AntipodalOptions::friction_cone_deg)
      .def_readwrite("line_radius", &AntipodalOptions::line_radius)
      .def_readwrite("seed", &AntipodalOptions::seed)
      .def_readwrite("num_threads", &AntipodalOptions::num_threads)
      .def("check", &AntipodalOptions::check);

  m.def(
      "_sample_antipodal_pairs",
      [](const py::array& points, const py::array& normals, const AntipodalOptions& options) {
        const PointsView p = points_arg(points, "points"), n = points_arg(normals, "normals");
        if (n.rows() != p.rows()) throw py::value_error("normals must have one row per point");
        std::vector<std::array<Index, 2>> pairs;
        {
          py::gil_scoped_release release;
          pairs = sample_antipodal_pairs(p, Points3(n), options);
        }
        std::vector<std::int64_t> flat;
        for (const auto& pr : pairs) flat.insert(flat.end(), {pr[0], pr[1]});
        return to_numpy(std::move(flat), {static_cast<py::ssize_t>(pairs.size()), 2});
      },
      py::arg("points"), py::arg("normals"), py::arg("options"));

  py::class_<GraspOptions>(m, "_GraspOptions")
      .def(py::init<>())
      .def_readwrite("table_height", &GraspOptions::table_height)
      .def_readwrite("table_clearance", &GraspOptions::table_clearance)
      .def_readwrite("approach_distance", &GraspOptions::approach_distance)
      .def_readwrite("friction_cone_deg", &GraspOptions::friction_cone_deg)
      .def_readwrite("min_width", &GraspOptions::min_width)
      .def_readwrite("width_margin", &GraspOptions::width_margin)
      .def_readwrite("min_contact_points", &GraspOptions::min_contact_points)
      .def_readwrite("contact_patch", &GraspOptions::contact_patch)
      .def_readwrite("closing_tolerance", &GraspOptions::closing_tolerance)
      .def_readwrite("oriented_normals", &GraspOptions::oriented_normals)
      .def_readwrite("preshape_margin", &GraspOptions::preshape_margin)
      .def_readwrite("surface_noise", &GraspOptions::surface_noise)
      .def_readwrite("strict_contacts", &GraspOptions::strict_contacts)
      .def_readwrite("silhouette_normals", &GraspOptions::silhouette_normals)
      .def_readwrite("recentre", &GraspOptions::recentre)
      .def_property(
          "preferred_approach",
          [](const GraspOptions& o) {
            const Eigen::Vector3d& v = o.preferred_approach;
            return to_numpy(std::vector<double>{v.x(), v.y(), v.z()}, {3});
          },
          [](GraspOptions& o, const py::array& v) {
            o.preferred_approach = vector_arg(v, "preferred_approach");
          })
      .def_readwrite("clearance_cap", &GraspOptions::clearance_cap)
      .def_readwrite("weight_antipodal", &GraspOptions::weight_antipodal)
      .def_readwrite("weight_width", &GraspOptions::weight_width)
      .def_readwrite("weight_approach", &GraspOptions::weight_approach)
      .def_readwrite("weight_clearance", &GraspOptions::weight_clearance)
      .def_readwrite("num_threads", &GraspOptions::num_threads)
      .def("check", &GraspOptions::check);

  py::class_<GraspScene>(m, "_GraspScene")
      .def(py::init([](const py::array& object, const py::array& normals, const py::array& obstacles,
                       const py::array& boxes, const py::array& fingers, double opening,
                       double pad_half_width, double pad_z_min, double pad_z_max, double cell_size) {
             const PointsView o = points_arg(object, "points"), n = points_arg(normals, "normals"),
                              b = points_arg(obstacles, "obstacles");
             GripperModel gripper;
             gripper.boxes = boxes_arg(boxes, fingers);
             gripper.opening = opening;
             gripper.pad_half_width = pad_half_width;
             gripper.pad_z_min = pad_z_min;
             gripper.pad_z_max = pad_z_max;
             py::gil_scoped_release release;
             return std::make_unique<GraspScene>(o, Points3(n), b, std::move(gripper), cell_size);
           }),
           py::arg("points"), py::arg("normals"), py::arg("obstacles"), py::arg("boxes"), py::arg("fingers"),
           py::arg("opening"), py::arg("pad_half_width"), py::arg("pad_z_min"), py::arg("pad_z_max"),
           py::arg("cell_size"))
      .def(
          "evaluate",
          [](const GraspScene& scene, const py::array& poses, const GraspOptions& options) {
            const std::vector<Transform> p = poses_arg(poses, "poses");
            std::vector<GraspEvaluation> evals;
            {
              py::gil_scoped_release release;
              evals = scene.evaluate(p, options);
            }
            return evaluations_to_numpy(evals);
          },
          py::arg("poses"), py::arg("options"))
      .def(
          "swept_boxes",
          [](const GraspScene& scene, double width, double approach_distance, double closing_tolerance,
             double opening) {
            return boxes_to_numpy(scene.swept_boxes(width, approach_distance, closing_tolerance, opening));
          },
          py::arg("width"), py::arg("approach_distance"), py::arg("closing_tolerance"), py::arg("opening"));
}

}  // namespace sgbot::bind
