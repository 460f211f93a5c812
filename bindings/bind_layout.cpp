// The layout cost and its minimiser (the native half of sgbot.graph.solver's warm start).
#include "convert.hpp"

#include "sgbot/layout.hpp"

#include <pybind11/stl.h>

#include <string>

namespace sgbot::bind {

namespace {

template <class T>
std::vector<T> vector_arg(const py::dict& kw, const char* name, const char* dtype_name) {
  if (!kw.contains(name)) throw py::value_error(std::string("terms: missing ") + name);
  const py::array a = kw[name].cast<py::array>();
  require_dtype<T>(a, name, dtype_name);
  if (a.ndim() != 1) throw py::value_error(std::string(name) + " must have shape (K,), got " + shape_str(a));
  const auto r = a.unchecked<T, 1>();
  std::vector<T> out(static_cast<std::size_t>(a.shape(0)));
  for (py::ssize_t i = 0; i < a.shape(0); ++i) out[static_cast<std::size_t>(i)] = r(i);
  return out;
}

layout::Centres centres_arg(const py::array& a, std::int64_t n, const char* name) {
  require_dtype<double>(a, name, "float64");
  if (a.ndim() != 2 || a.shape(0) != n || a.shape(1) != 2)
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(n) + ", 2), got " +
                          shape_str(a));
  const auto r = a.unchecked<double, 2>();
  layout::Centres c(n, 2);
  for (py::ssize_t i = 0; i < n; ++i) c.row(i) << r(i, 0), r(i, 1);
  if (!c.allFinite()) throw py::value_error(std::string(name) + " must be finite");
  return c;
}

struct Problem {
  layout::Terms terms;
  layout::Weights weights;
};

}  // namespace

void bind_layout(py::module_& m) {
  py::class_<Problem>(m, "_LayoutProblem")
      .def(py::init([](std::int64_t num_nodes, const py::tuple& weights, const py::dict& kw) {
             if (weights.size() != 5)
               throw py::value_error("weights must be (hard, space, align, centre, home)");
             auto p = std::make_unique<Problem>();
             p->weights = {weights[0].cast<double>(), weights[1].cast<double>(), weights[2].cast<double>(),
                           weights[3].cast<double>(), weights[4].cast<double>()};
             layout::Terms& t = p->terms;
             t.num_nodes = num_nodes;
             using I = std::int64_t;
             t.order_a = vector_arg<I>(kw, "order_a", "int64");
             t.order_b = vector_arg<I>(kw, "order_b", "int64");
             t.order_axis = vector_arg<I>(kw, "order_axis", "int64");
             t.order_sign = vector_arg<double>(kw, "order_sign", "float64");
             t.order_clear = vector_arg<double>(kw, "order_clear", "float64");
             t.order_space = vector_arg<double>(kw, "order_space", "float64");
             t.align_a = vector_arg<I>(kw, "align_a", "int64");
             t.align_b = vector_arg<I>(kw, "align_b", "int64");
             t.align_axis = vector_arg<I>(kw, "align_axis", "int64");
             t.align_offset = vector_arg<double>(kw, "align_offset", "float64");
             t.close_a = vector_arg<I>(kw, "close_a", "int64");
             t.close_b = vector_arg<I>(kw, "close_b", "int64");
             t.close_limit = vector_arg<double>(kw, "close_limit", "float64");
             t.close_dz = vector_arg<double>(kw, "close_dz", "float64");
             t.sym_a = vector_arg<I>(kw, "sym_a", "int64");
             t.sym_b = vector_arg<I>(kw, "sym_b", "int64");
             t.support_a = vector_arg<I>(kw, "support_a", "int64");
             t.support_b = vector_arg<I>(kw, "support_b", "int64");
             t.support_limit_x = vector_arg<double>(kw, "support_limit_x", "float64");
             t.support_limit_y = vector_arg<double>(kw, "support_limit_y", "float64");
             t.pair_a = vector_arg<I>(kw, "pair_a", "int64");
             t.pair_b = vector_arg<I>(kw, "pair_b", "int64");
             t.pair_gap_x = vector_arg<double>(kw, "pair_gap_x", "float64");
             t.pair_gap_y = vector_arg<double>(kw, "pair_gap_y", "float64");
             t.pull_nodes = vector_arg<I>(kw, "pull_nodes", "int64");
             if (!kw.contains("centre")) throw py::value_error("terms: missing centre");
             const auto c = kw["centre"].cast<py::tuple>();
             t.centre_x = c[0].cast<double>();
             t.centre_y = c[1].cast<double>();
             layout::check_terms(t);
             return p;
           }),
           py::arg("num_nodes"), py::arg("weights"), py::arg("terms"))
      .def(
          "cost",
          [](const Problem& p, const py::array& P, double soft, double pull, const py::object& home,
             const std::vector<std::int64_t>& variable) {
            const std::int64_t n = p.terms.num_nodes;
            const layout::Centres c = centres_arg(P, n, "P");
            layout::Centres h;
            if (!home.is_none()) h = centres_arg(home.cast<py::array>(), n, "home");
            layout::Centres G;
            const double f =
                layout::cost(p.terms, p.weights, soft, pull, c, home.is_none() ? nullptr : &h, variable, &G);
            return py::make_tuple(f, to_numpy(std::move(G)));
          },
          py::arg("P"), py::arg("soft"), py::arg("pull"), py::arg("home"), py::arg("variable"))
      .def(
          "minimize",
          [](const Problem& p, const py::array& P0, const std::vector<std::int64_t>& variable,
             const py::array& lo, const py::array& hi, double soft, double pull, const py::object& home,
             int max_iter) {
            const std::int64_t n = p.terms.num_nodes;
            const layout::Centres c = centres_arg(P0, n, "P0"), l = centres_arg(lo, n, "lo"),
                                  u = centres_arg(hi, n, "hi");
            layout::Centres h;
            if (!home.is_none()) h = centres_arg(home.cast<py::array>(), n, "home");
            layout::MinimizeOptions opt;
            opt.max_iter = max_iter;
            layout::MinimizeResult r;
            {
              py::gil_scoped_release release;
              r = layout::minimize(p.terms, p.weights, soft, pull, c, home.is_none() ? nullptr : &h, variable,
                                   l, u, opt);
            }
            return py::make_tuple(to_numpy(std::move(r.P)), r.cost, r.iterations, r.evaluations);
          },
          py::arg("P0"), py::arg("variable"), py::arg("lo"), py::arg("hi"), py::arg("soft"), py::arg("pull"),
          py::arg("home"), py::arg("max_iter"));
}

}  // namespace sgbot::bind
