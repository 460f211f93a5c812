add_library(sgbot_core STATIC
  src/backproject.cpp
  src/filters.cpp
  src/kdtree.cpp
  src/match.cpp
  src/occupancy.cpp
  src/collision.cpp
  src/layout.cpp
  src/plane.cpp
  src/plane_ransac.cpp
  src/tabletop.cpp
  src/organised_clusters.cpp
  src/grasp.cpp
)
add_library(sgbot::core ALIAS sgbot_core)
target_include_directories(sgbot_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Eigen and nanoflann are header-only and appear in our public headers.
target_link_libraries(sgbot_core
  PUBLIC Eigen3::Eigen nanoflann::nanoflann Threads::Threads
  PRIVATE fcl Qhull::qhull_r opencv_core opencv_imgproc pcl_common pcl_sample_consensus pcl_segmentation)
sgbot_target_options(sgbot_core)
# PCL's imported targets carry its include directories (system headers, no warnings from them); its
# definitions are only needed where its headers are included.
set_source_files_properties(src/plane_ransac.cpp PROPERTIES COMPILE_DEFINITIONS "${PCL_DEFINITIONS}")
