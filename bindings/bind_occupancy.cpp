// Occupancy distances.
#include "convert.hpp"

#include "sgbot/occupancy.hpp"

namespace sgbot::bind {

void bind_occupancy(py::module_& m) {
  m.def(
      "_occupancy_distances",
      [](const py::list& goals, const py::list& others, bool projected, double max_distance,
         const py::object& skip, int num_threads) {
        const std::vector<PointsView> g = points_list_arg(goals, "goals"),
                                      o = points_list_arg(others, "others");
        std::vector<char> skip_flags;
        if (!skip.is_none()) {
          const py::array s = skip.cast<py::array>();
          require_dtype<bool>(s, "skip", "bool");
          if (s.ndim() != 2 || s.shape(0) != static_cast<py::ssize_t>(g.size()) ||
              s.shape(1) != static_cast<py::ssize_t>(o.size()))
            throw py::value_error("skip must have shape (len(goals), len(others)) = (" +
                                  std::to_string(g.size()) + ", " + std::to_string(o.size()) + "), got " +
                                  shape_str(s));
          const auto r = s.unchecked<bool, 2>();
          skip_flags.resize(g.size() * o.size());
          for (std::size_t i = 0; i < g.size(); ++i)
            for (std::size_t j = 0; j < o.size(); ++j)
              skip_flags[i * o.size() + j] = r(static_cast<py::ssize_t>(i), static_cast<py::ssize_t>(j));
        }
        std::vector<double> d;
        {
          py::gil_scoped_release release;
          const OccupancyIndex index(o, projected, max_distance);
          d = index.distance_matrix(g, skip_flags, num_threads);
        }
        return to_numpy(std::move(d),
                        {static_cast<py::ssize_t>(g.size()), static_cast<py::ssize_t>(o.size())});
      },
      py::arg("goals"), py::arg("others"), py::arg("projected"), py::arg("max_distance"), py::arg("skip"),
      py::arg("num_threads"));
}

}  // namespace sgbot::bind
