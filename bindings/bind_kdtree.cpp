// The KD-tree.
#include "convert.hpp"

#include "sgbot/kdtree.hpp"

namespace sgbot::bind {

void bind_kdtree(py::module_& m) {
  py::class_<KDTree>(m, "_KDTree")
      .def(py::init([](const py::array& points, int leaf_size) {
             const PointsView p = points_arg(points, "points");
             py::gil_scoped_release release;
             return std::make_unique<KDTree>(p, leaf_size);
           }),
           py::arg("points"), py::arg("leaf_size"))
      .def_property_readonly("size", &KDTree::size)
      .def_property_readonly("points",
                             [](const KDTree& t) {
                               // A read-only view into the tree's own copy, kept alive by the tree.
                               py::array_t<double> a({t.size(), Index{3}}, t.points().data(), py::cast(&t));
                               a.attr("setflags")(py::arg("write") = false);
                               return a;
                             })
      .def(
          "query",
          [](const KDTree& t, const py::array& x, int k, double max_distance, int num_threads) {
            const PointsView q = points_arg(x, "x");
            std::vector<double> d;
            std::vector<Index> i;
            {
              py::gil_scoped_release release;
              t.query(q, k, max_distance, num_threads, d, i);
            }
            const auto rows = static_cast<py::ssize_t>(q.rows());
            return py::make_tuple(to_numpy(std::move(d), {rows, k}), to_numpy(std::move(i), {rows, k}));
          },
          py::arg("x"), py::arg("k"), py::arg("max_distance"), py::arg("num_threads"))
      .def(
          "query_radius",
          [](const KDTree& t, const py::array& x, double r, bool sort, int num_threads) {
            const PointsView q = points_arg(x, "x");
            std::vector<Index> i, o;
            std::vector<double> d;
            {
              py::gil_scoped_release release;
              t.query_radius(q, r, sort, num_threads, i, d, o);
            }
            const auto n = static_cast<py::ssize_t>(i.size());
            const auto no = static_cast<py::ssize_t>(o.size());
            return py::make_tuple(to_numpy(std::move(i), {n}), to_numpy(std::move(d), {n}),
                                  to_numpy(std::move(o), {no}));
          },
          py::arg("x"), py::arg("r"), py::arg("sort"), py::arg("num_threads"));
}

}  // namespace sgbot::bind
