// Convex hulls and FCL collision checks.
#include "convert.hpp"

#include "sgbot/collision.hpp"

#include <pybind11/stl.h>

namespace sgbot::bind {

namespace {
// The two poses of a pairwise check, converted and checked to be rigid.
std::pair<Transform, Transform> pose_pair(const py::array& T_a, const py::array& T_b) {
  const Transform ta = matrix_arg<4, 4>(T_a, "T_world_self"), tb = matrix_arg<4, 4>(T_b, "T_world_other");
  require_rigid(ta, "T_world_self");
  require_rigid(tb, "T_world_other");
  return {ta, tb};
}
}  // namespace

void bind_collision(py::module_& m) {
  py::class_<ConvexHull>(m, "_ConvexHull")
      .def(py::init([](const py::array& points) {
             const PointsView p = points_arg(points, "points");
             py::gil_scoped_release release;
             return std::make_unique<ConvexHull>(p);
           }),
           py::arg("points"))
      .def_property_readonly("vertices", [](const ConvexHull& h) { return to_numpy(Points3(h.vertices())); })
      .def_property_readonly("triangles",
                             [](const ConvexHull& h) {
                               std::vector<std::int32_t> t = h.triangles();
                               const auto f = static_cast<py::ssize_t>(t.size() / 3);
                               return to_numpy(std::move(t), {f, 3});
                             })
      .def_property_readonly("volume", &ConvexHull::volume)
      .def(
          "collide",
          [](const ConvexHull& a, const py::array& T_a, const ConvexHull& b, const py::array& T_b) {
            const auto [ta, tb] = pose_pair(T_a, T_b);
            return a.collide(ta, b, tb);
          },
          py::arg("T_world_a"), py::arg("other"), py::arg("T_world_b"))
      .def(
          "distance",
          [](const ConvexHull& a, const py::array& T_a, const ConvexHull& b, const py::array& T_b) {
            const auto [ta, tb] = pose_pair(T_a, T_b);
            return a.distance(ta, b, tb);
          },
          py::arg("T_world_a"), py::arg("other"), py::arg("T_world_b"))
      .def(
          "collide_many",
          [](const ConvexHull& a, const py::array& T_a, const std::vector<const ConvexHull*>& others,
             const py::array& Ts) {
            const Transform ta = matrix_arg<4, 4>(T_a, "T_world_a");
            require_rigid(ta, "T_world_a");
            require_dtype<double>(Ts, "T_world_others", "float64");
            if (Ts.ndim() != 3 || Ts.shape(0) != static_cast<py::ssize_t>(others.size()) ||
                Ts.shape(1) != 4 || Ts.shape(2) != 4)
              throw py::value_error("T_world_others must have shape (len(others), 4, 4), got " +
                                    shape_str(Ts));
            const auto r = Ts.unchecked<double, 3>();
            std::vector<Transform> poses(others.size());
            for (std::size_t k = 0; k < others.size(); ++k) {
              for (int i = 0; i < 4; ++i)
                for (int j = 0; j < 4; ++j) poses[k](i, j) = r(static_cast<py::ssize_t>(k), i, j);
              require_rigid(poses[k], ("T_world_others[" + std::to_string(k) + "]").c_str());
            }
            std::vector<std::uint8_t> hit(others.size(), 0);
            {
              py::gil_scoped_release release;
              for (std::size_t k = 0; k < others.size(); ++k) hit[k] = a.collide(ta, *others[k], poses[k]);
            }
            py::array_t<bool> out(static_cast<py::ssize_t>(others.size()));
            auto w = out.mutable_unchecked<1>();
            for (std::size_t k = 0; k < others.size(); ++k) w(static_cast<py::ssize_t>(k)) = hit[k] != 0;
            return out;
          },
          py::arg("T_world_a"), py::arg("others"), py::arg("T_world_others"));
}

}  // namespace sgbot::bind
