// Geometric segmentation: the RANSAC plane fit and the table-top segmentation.
#include "convert.hpp"

#include "sgbot/segment.hpp"

#include <pybind11/stl.h>

#include <optional>

namespace sgbot::bind {

namespace {

template <int N>
std::optional<Eigen::Matrix<double, N, 1>> optional_vector(const py::object& value, const char* name) {
  if (value.is_none()) return std::nullopt;
  const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(value);
  if (!a || a.ndim() != 1 || a.shape(0) != N)
    throw py::value_error(std::string(name) + " must be None or a length-" + std::to_string(N) + " vector");
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v[i] = a.at(i);
  return v;
}

template <int N>
py::object optional_to_python(const std::optional<Eigen::Matrix<double, N, 1>>& v) {
  if (!v) return py::none();
  py::array_t<double> out(N);
  for (int i = 0; i < N; ++i) out.mutable_at(i) = (*v)[i];
  return std::move(out);
}

template <int N>
py::array_t<double> vector_to_numpy(const Eigen::Matrix<double, N, 1>& v) {
  py::array_t<double> out(N);
  for (int i = 0; i < N; ++i) out.mutable_at(i) = v[i];
  return out;
}

TabletopInput input_arg(const py::array& depth, const py::array& K, const py::object& rgb) {
  require_dtype<float>(depth, "depth", "float32 (metres)");
  if (depth.ndim() != 2 || depth.shape(0) == 0 || depth.shape(1) == 0)
    throw py::value_error("depth must be a non-empty (H, W) image, got shape " + shape_str(depth));
  require_c_contiguous(depth, "depth");
  TabletopInput in;
  in.depth = static_cast<const float*>(depth.data());
  in.height = static_cast<int>(depth.shape(0));
  in.width = static_cast<int>(depth.shape(1));
  in.K = matrix_arg<3, 3>(K, "K");
  if (!rgb.is_none()) {
    const auto image = rgb.cast<py::array>();
    require_dtype<std::uint8_t>(image, "rgb", "uint8");
    if (image.ndim() != 3 || image.shape(0) != in.height || image.shape(1) != in.width || image.shape(2) != 3)
      throw py::value_error("rgb must have shape (H, W, 3) = (" + std::to_string(in.height) + ", " +
                            std::to_string(in.width) + ", 3), the depth's size, got " + shape_str(image));
    require_c_contiguous(image, "rgb");
    in.rgb = static_cast<const std::uint8_t*>(image.data());
  }
  return in;
}

}  // namespace

void bind_segment(py::module_& m) {
  m.def(
      "_fit_plane",
      [](const py::array& points, double distance, int iterations, const py::object& axis,
         double max_angle_deg, const py::object& viewpoint, std::uint64_t seed, int refine_iterations) {
        const PointsView p = points_arg(points, "points");
        PlaneFitOptions o;
        o.distance = distance;
        o.iterations = iterations;
        o.axis = optional_vector<3>(axis, "axis");
        o.max_angle_deg = max_angle_deg;
        const auto view = optional_vector<3>(viewpoint, "viewpoint");
        if (view) o.viewpoint = *view;
        o.seed = seed;
        o.refine_iterations = refine_iterations;
        PlaneFit fit;
        {
          py::gil_scoped_release release;
          fit = fit_plane(p, o);
        }
        const auto n = static_cast<py::ssize_t>(fit.inliers.size());
        return py::make_tuple(vector_to_numpy<3>(fit.normal), fit.offset,
                              to_numpy(std::move(fit.inliers), {n}));
      },
      py::arg("points"), py::arg("distance"), py::arg("iterations"), py::arg("axis"),
      py::arg("max_angle_deg"), py::arg("viewpoint"), py::arg("seed"), py::arg("refine_iterations"));

  py::class_<TabletopOptions>(m, "_TabletopOptions")
      .def(py::init<>())
      .def_readwrite("depth_min", &TabletopOptions::depth_min)
      .def_readwrite("depth_max", &TabletopOptions::depth_max)
      .def_property(
          "plane", [](const TabletopOptions& o) { return optional_to_python<4>(o.plane); },
          [](TabletopOptions& o, const py::object& v) { o.plane = optional_vector<4>(v, "plane"); })
      .def_property(
          "axis", [](const TabletopOptions& o) { return optional_to_python<3>(o.axis); },
          [](TabletopOptions& o, const py::object& v) { o.axis = optional_vector<3>(v, "axis"); })
      .def_readwrite("max_angle_deg", &TabletopOptions::max_angle_deg)
      .def_readwrite("plane_distance", &TabletopOptions::plane_distance)
      .def_readwrite("plane_iterations", &TabletopOptions::plane_iterations)
      .def_readwrite("sample_stride", &TabletopOptions::sample_stride)
      .def_readwrite("min_table_share", &TabletopOptions::min_table_share)
      .def_readwrite("max_height", &TabletopOptions::max_height)
      .def_readwrite("certain_height", &TabletopOptions::certain_height)
      .def_readwrite("min_height", &TabletopOptions::min_height)
      .def_readwrite("colour_min_height", &TabletopOptions::colour_min_height)
      .def_readwrite("colour_distance", &TabletopOptions::colour_distance)
      .def_readwrite("smooth_pixels", &TabletopOptions::smooth_pixels)
      .def_readwrite("neighbour_distance", &TabletopOptions::neighbour_distance)
      .def_readwrite("edge_chroma", &TabletopOptions::edge_chroma)
      .def_readwrite("min_pixels", &TabletopOptions::min_pixels)
      .def_readwrite("seed", &TabletopOptions::seed)
      .def_readwrite("num_threads", &TabletopOptions::num_threads)
      .def("check", [](const TabletopOptions& o) { check_tabletop_options(o); });

  m.def(
      "_segment_tabletop",
      [](const py::array& depth, const py::array& K, const py::object& rgb, const TabletopOptions& options) {
        const TabletopInput in = input_arg(depth, K, rgb);
        TabletopResult r;
        {
          py::gil_scoped_release release;
          r = segment_tabletop(in, options);
        }
        const py::ssize_t H = in.height, W = in.width;
        py::dict d;
        d["labels"] = to_numpy(std::move(r.labels), {H, W});
        d["heights"] = to_numpy(std::move(r.heights), {H, W});
        d["table_mask"] = to_numpy(std::move(r.table_mask), {H, W});
        d["plane"] = vector_to_numpy<4>(r.plane);
        d["count"] = r.count;
        d["table_colour"] = vector_to_numpy<3>(r.table_colour);
        d["seconds"] = r.seconds;
        return d;
      },
      py::arg("depth"), py::arg("K"), py::arg("rgb"), py::arg("options"));
}

}  // namespace sgbot::bind
