add_library(sgbot_core STATIC
  src/backproject.cpp
  src/filters.cpp
  src/kdtree.cpp
  src/match.cpp
  src/occupancy.cpp
  src/collision.cpp
  src/layout.cpp
)
add_library(sgbot::core ALIAS sgbot_core)
target_include_directories(sgbot_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Eigen and nanoflann are header-only and appear in our public headers.
target_link_libraries(sgbot_core
  PUBLIC Eigen3::Eigen nanoflann::nanoflann Threads::Threads
  PRIVATE fcl Qhull::qhull_r opencv_core opencv_imgproc)
sgbot_target_options(sgbot_core)
