// The extension module sgbot._core. Its names are private: the public API lives in python/sgbot/.
#include "convert.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "sgbot's native geometry core (use the sgbot package, not this module directly)";
  m.attr("__version__") = SGBOT_VERSION;
  sgbot::bind::bind_geometry(m);
  sgbot::bind::bind_kdtree(m);
  sgbot::bind::bind_match(m);
  sgbot::bind::bind_occupancy(m);
  sgbot::bind::bind_collision(m);
  sgbot::bind::bind_layout(m);
  sgbot::bind::bind_segment(m);
  sgbot::bind::bind_grasp(m);
}
