// Multi-seed ICP matching.
#include "convert.hpp"

#include "sgbot/match.hpp"

#include <pybind11/stl.h>

namespace sgbot::bind {

namespace {

std::vector<Eigen::Matrix3d> seeds_arg(const py::array& seeds) {
  require_dtype<double>(seeds, "seeds", "float64");
  if (seeds.ndim() != 3 || seeds.shape(1) != 3 || seeds.shape(2) != 3 || seeds.shape(0) < 1)
    throw py::value_error("seeds must have shape (K, 3, 3) with K >= 1, got " + shape_str(seeds));
  const auto r = seeds.unchecked<double, 3>();
  std::vector<Eigen::Matrix3d> out(static_cast<std::size_t>(seeds.shape(0)));
  for (py::ssize_t k = 0; k < seeds.shape(0); ++k) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) out[static_cast<std::size_t>(k)](i, j) = r(k, i, j);
    const Eigen::Matrix3d& R = out[static_cast<std::size_t>(k)];
    if (!R.allFinite() || (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
        R.determinant() < 0.0)
      throw py::value_error("seeds[" + std::to_string(k) +
                            "] must be a rotation matrix (orthonormal, det +1)");
  }
  return out;
}

py::dict result_dict(const MatchResult& r) {
  py::dict d;
  d["T"] = to_numpy(r.T);
  d["score"] = r.score;
  d["residual"] = r.residual;
  d["inlier_fraction"] = r.inlier_fraction;
  d["seed_index"] = r.seed_index;
  d["iterations"] = r.iterations;
  d["converged"] = r.converged;
  d["seeds_tried"] = r.seeds_tried;
  return d;
}

py::array_t<double> rotations_to_numpy(const std::vector<Eigen::Matrix3d>& rotations) {
  py::array_t<double> out({static_cast<py::ssize_t>(rotations.size()), py::ssize_t{3}, py::ssize_t{3}});
  auto w = out.mutable_unchecked<3>();
  for (std::size_t k = 0; k < rotations.size(); ++k)
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) w(static_cast<py::ssize_t>(k), i, j) = rotations[k](i, j);
  return out;
}

}  // namespace

void bind_match(py::module_& m) {
  py::class_<MatchOptions>(m, "_MatchOptions")
      .def(py::init<>())
      .def_readwrite("max_correspondence_distance", &MatchOptions::max_correspondence_distance)
      .def_readwrite("max_iterations", &MatchOptions::max_iterations)
      .def_readwrite("translation_tolerance", &MatchOptions::translation_tolerance)
      .def_readwrite("rotation_tolerance", &MatchOptions::rotation_tolerance)
      .def_readwrite("coarse_points", &MatchOptions::coarse_points)
      .def_readwrite("coarse_iterations", &MatchOptions::coarse_iterations)
      .def_readwrite("coarse_distance_factor", &MatchOptions::coarse_distance_factor)
      .def_readwrite("relative_score_tolerance", &MatchOptions::relative_score_tolerance)
      .def_readwrite("refine_top", &MatchOptions::refine_top)
      .def_readwrite("num_threads", &MatchOptions::num_threads)
      .def_readwrite("align_centroids", &MatchOptions::align_centroids)
      .def("check", [](const MatchOptions& o) { check_match_options(o); });

  m.def(
      "_match",
      [](const py::array& P, const py::array& Q, const py::array& seeds, const MatchOptions& options) {
        const PointsView p = points_arg(P, "P"), q = points_arg(Q, "Q");
        const std::vector<Eigen::Matrix3d> s = seeds_arg(seeds);
        MatchResult r;
        {
          py::gil_scoped_release release;
          r = match(p, q, s, options);
        }
        return result_dict(r);
      },
      py::arg("P"), py::arg("Q"), py::arg("seeds"), py::arg("options"));

  m.def(
      "_match_batch",
      [](const py::list& Ps, const py::list& Qs, const py::array& seeds, const MatchOptions& options) {
        const std::vector<PointsView> p = points_list_arg(Ps, "Ps"), q = points_list_arg(Qs, "Qs");
        const std::vector<Eigen::Matrix3d> s = seeds_arg(seeds);
        std::vector<MatchResult> results;
        {
          py::gil_scoped_release release;
          results = match_batch(p, q, s, options);
        }
        py::list out;
        for (const auto& r : results) out.append(result_dict(r));
        return out;
      },
      py::arg("Ps"), py::arg("Qs"), py::arg("seeds"), py::arg("options"));

  m.def(
      "_euler_grid_rotations",
      [](const std::vector<double>& values) { return rotations_to_numpy(euler_grid_rotations(values)); },
      py::arg("values"));
  m.def(
      "_yaw_rotations", [](int count, bool flip) { return rotations_to_numpy(yaw_rotations(count, flip)); },
      py::arg("count"), py::arg("flip"));
  m.def(
      "_distinct_rotations",
      [](const py::array& rotations, double tol) { return distinct_rotations(seeds_arg(rotations), tol); },
      py::arg("rotations"), py::arg("tol"));
}

}  // namespace sgbot::bind
