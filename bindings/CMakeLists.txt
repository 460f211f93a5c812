find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

pybind11_add_module(_core MODULE
  module.cpp
  bind_geometry.cpp
  bind_kdtree.cpp
  bind_match.cpp
  bind_occupancy.cpp
  bind_collision.cpp
  bind_layout.cpp
  bind_segment.cpp
  bind_grasp.cpp
)
target_link_libraries(_core PRIVATE sgbot::core)
sgbot_target_options(_core)
target_compile_definitions(_core PRIVATE SGBOT_VERSION="${PROJECT_VERSION}")
install(TARGETS _core LIBRARY DESTINATION sgbot)
