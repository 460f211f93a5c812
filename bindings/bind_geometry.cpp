// Back-projection and point-cloud filters.
#include "convert.hpp"

#include "sgbot/backproject.hpp"
#include "sgbot/filters.hpp"

#include <pybind11/stl.h>

namespace sgbot::bind {

namespace {

DepthView depth_arg(const py::array& depth) {
  if (depth.ndim() != 2) throw py::value_error("depth must have shape (H, W), got " + shape_str(depth));
  require_c_contiguous(depth, "depth");
  DepthView view;
  view.height = static_cast<int>(depth.shape(0));
  view.width = static_cast<int>(depth.shape(1));
  if (depth.dtype().is(py::dtype::of<float>()))
    view.f32 = static_cast<const float*>(depth.data());
  else if (depth.dtype().is(py::dtype::of<std::uint16_t>()))
    view.u16 = static_cast<const std::uint16_t*>(depth.data());
  else
    throw py::type_error("depth must have dtype float32 (metres) or uint16 (units of depth_scale), got " +
                         std::string(py::str(depth.dtype())));
  return view;
}

BackprojectOptions options_arg(const py::object& T_world_camera, double depth_min, double depth_max,
                               double depth_scale, int erode_pixels) {
  BackprojectOptions o;
  o.depth_min = depth_min;
  o.depth_max = depth_max;
  o.depth_scale = depth_scale;
  o.erode_pixels = erode_pixels;
  if (!T_world_camera.is_none())
    o.T_world_camera = matrix_arg<4, 4>(T_world_camera.cast<py::array>(), "T_world_camera");
  return o;
}

}  // namespace

void bind_geometry(py::module_& m) {
  m.def(
      "_backproject",
      [](const py::array& depth, const py::array& K, const py::object& T_world_camera, double depth_min,
         double depth_max, double depth_scale) {
        const DepthView view = depth_arg(depth);
        const Eigen::Matrix3d k = matrix_arg<3, 3>(K, "K");
        const BackprojectOptions o = options_arg(T_world_camera, depth_min, depth_max, depth_scale, 0);
        Points3 points;
        {
          py::gil_scoped_release release;
          points = backproject(view, k, o);
        }
        return to_numpy(std::move(points));
      },
      py::arg("depth"), py::arg("K"), py::arg("T_world_camera"), py::arg("depth_min"), py::arg("depth_max"),
      py::arg("depth_scale"));

  m.def(
      "_backproject_instances",
      [](const py::array& depth, const py::array& labels, const py::array& K,
         const py::object& T_world_camera, double depth_min, double depth_max, double depth_scale,
         int erode_pixels, const std::vector<std::int32_t>& ignore_labels) {
        const DepthView view = depth_arg(depth);
        require_dtype<std::int32_t>(labels, "labels", "int32");
        if (labels.ndim() != 2 || labels.shape(0) != view.height || labels.shape(1) != view.width)
          throw py::value_error("labels must have the depth's shape (" + std::to_string(view.height) + ", " +
                                std::to_string(view.width) + "), got " + shape_str(labels));
        require_c_contiguous(labels, "labels");
        const Eigen::Matrix3d k = matrix_arg<3, 3>(K, "K");
        const BackprojectOptions o =
            options_arg(T_world_camera, depth_min, depth_max, depth_scale, erode_pixels);
        InstanceClouds clouds;
        {
          py::gil_scoped_release release;
          clouds = backproject_instances(view, static_cast<const std::int32_t*>(labels.data()), k, o,
                                         ignore_labels);
        }
        const auto num_labels = static_cast<py::ssize_t>(clouds.labels.size());
        const auto num_offsets = static_cast<py::ssize_t>(clouds.offsets.size());
        return py::make_tuple(to_numpy(std::move(clouds.points)),
                              to_numpy(std::move(clouds.labels), {num_labels}),
                              to_numpy(std::move(clouds.offsets), {num_offsets}));
      },
      py::arg("depth"), py::arg("labels"), py::arg("K"), py::arg("T_world_camera"), py::arg("depth_min"),
      py::arg("depth_max"), py::arg("depth_scale"), py::arg("erode_pixels"), py::arg("ignore_labels"));

  m.def(
      "_voxel_downsample",
      [](const py::array& points, double voxel_size) {
        const PointsView p = points_arg(points, "points");
        Points3 out;
        {
          py::gil_scoped_release release;
          out = voxel_downsample(p, voxel_size);
        }
        return to_numpy(std::move(out));
      },
      py::arg("points"), py::arg("voxel_size"));

  m.def(
      "_remove_statistical_outliers",
      [](const py::array& points, int k, double std_ratio, int num_threads) {
        const PointsView p = points_arg(points, "points");
        OutlierResult r;
        {
          py::gil_scoped_release release;
          r = remove_statistical_outliers(p, k, std_ratio, num_threads);
        }
        const auto n_kept = static_cast<py::ssize_t>(r.kept.size());
        const auto n = static_cast<py::ssize_t>(r.mean_distance.size());
        return py::make_tuple(to_numpy(std::move(r.points)), to_numpy(std::move(r.kept), {n_kept}),
                              to_numpy(std::move(r.mean_distance), {n}));
      },
      py::arg("points"), py::arg("k"), py::arg("std_ratio"), py::arg("num_threads"));

  m.def(
      "_farthest_point_sampling",
      [](const py::array& points, Index count, Index start_index) {
        const PointsView p = points_arg(points, "points");
        std::vector<Index> idx;
        {
          py::gil_scoped_release release;
          idx = farthest_point_sampling(p, count, start_index);
        }
        const auto n = static_cast<py::ssize_t>(idx.size());
        return to_numpy(std::move(idx), {n});
      },
      py::arg("points"), py::arg("count"), py::arg("start_index"));
}

}  // namespace sgbot::bind
