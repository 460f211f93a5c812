// Conversions and argument checks between NumPy and the sgbot core. Nothing here computes.
//
// Inputs are taken as py::array and checked strictly (dtype, shape, C order) so that a view can be
// mapped without a copy; the Python layer converts friendlier inputs before calling in. Outputs are
// moved to the heap and handed to NumPy with a capsule that owns them: no copy either way.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "sgbot/types.hpp"

#include <string>
#include <vector>

namespace sgbot::bind {

namespace py = pybind11;

inline std::string shape_str(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d) s += (d ? ", " : "") + std::to_string(a.shape(d));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

template <class T>
void require_dtype(const py::array& a, const char* name, const char* dtype_name) {
  if (!a.dtype().is(py::dtype::of<T>()))
    throw py::type_error(std::string(name) + " must have dtype " + dtype_name + ", got " +
                         std::string(py::str(a.dtype())));
}

inline void require_c_contiguous(const py::array& a, const char* name) {
  if (!(a.flags() & py::array::c_style)) throw py::value_error(std::string(name) + " must be C-contiguous");
}

/// An (N, 3) float64 C-contiguous array as a view of points.
inline PointsView points_arg(const py::array& a, const char* name) {
  require_dtype<double>(a, name, "float64");
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw py::value_error(std::string(name) + " must have shape (N, 3), got " + shape_str(a));
  require_c_contiguous(a, name);
  return view_points(static_cast<const double*>(a.data()), static_cast<Index>(a.shape(0)));
}

template <int Rows, int Cols>
Eigen::Matrix<double, Rows, Cols> matrix_arg(const py::array& a, const char* name) {
  require_dtype<double>(a, name, "float64");
  if (a.ndim() != 2 || a.shape(0) != Rows || a.shape(1) != Cols)
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(Rows) + ", " +
                          std::to_string(Cols) + "), got " + shape_str(a));
  Eigen::Matrix<double, Rows, Cols> m;
  const auto r = a.unchecked<double, 2>();
  for (int i = 0; i < Rows; ++i)
    for (int j = 0; j < Cols; ++j) m(i, j) = r(i, j);
  return m;
}

/// Hands an (N, Cols) row-major matrix (points, table-plane centres) to NumPy without copying: the
/// capsule owns the moved matrix.
template <int Cols>
py::array_t<double> to_numpy(Eigen::Matrix<double, Eigen::Dynamic, Cols, Eigen::RowMajor>&& rows) {
  using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Cols, Eigen::RowMajor>;
  auto* owned = new Matrix(std::move(rows));
  py::capsule free_when_done(owned, [](void* p) { delete static_cast<Matrix*>(p); });
  return py::array_t<double>({static_cast<py::ssize_t>(owned->rows()), py::ssize_t{Cols}}, owned->data(),
                             free_when_done);
}

template <class T>
py::array_t<T> to_numpy(std::vector<T>&& values, std::vector<py::ssize_t> shape) {
  auto* owned = new std::vector<T>(std::move(values));
  py::capsule free_when_done(owned, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>(shape, owned->data(), free_when_done);
}

inline py::array_t<double> to_numpy(const Eigen::Matrix4d& T) {
  py::array_t<double> out({4, 4});
  auto w = out.mutable_unchecked<2>();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) w(i, j) = T(i, j);
  return out;
}

/// A list of (N_i, 3) arrays as views; the list keeps the arrays alive for the call.
inline std::vector<PointsView> points_list_arg(const py::list& arrays, const char* name) {
  std::vector<PointsView> views;
  views.reserve(arrays.size());
  for (std::size_t i = 0; i < arrays.size(); ++i) {
    const std::string item = std::string(name) + "[" + std::to_string(i) + "]";
    views.push_back(points_arg(arrays[i].cast<py::array>(), item.c_str()));
  }
  return views;
}

void bind_geometry(py::module_& m);
void bind_kdtree(py::module_& m);
void bind_match(py::module_& m);
void bind_occupancy(py::module_& m);
void bind_collision(py::module_& m);
void bind_layout(py::module_& m);
void bind_segment(py::module_& m);
void bind_grasp(py::module_& m);

}  // namespace sgbot::bind
