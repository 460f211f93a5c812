# System packages only (Debian 12: libeigen3-dev libfcl-dev libqhull-dev libopencv-dev libnanoflann-dev
# libpcl-dev, and for tests/benchmarks libgtest-dev libbenchmark-dev). Nothing is fetched.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nanoflann REQUIRED)
find_package(fcl REQUIRED)            # the exported target is plain `fcl`
find_package(Qhull REQUIRED)          # Qhull::qhull_r, the re-entrant C library
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
find_package(Threads REQUIRED)

# PCL: the core's RANSAC plane fit (SACSegmentation: segmentation and what it needs), and the
# benchmarks' reference ICP (registration). PCL's config pulls VTK (for pcl_2d), whose config wants MPI's
# C bindings and fails in a CXX-only project; we never use PCL's visualisation, so keep VTK out entirely.
set(CMAKE_DISABLE_FIND_PACKAGE_VTK TRUE)
set(SGBOT_PCL_COMPONENTS common sample_consensus search segmentation)
if(SGBOT_BUILD_BENCHMARKS)
  list(APPEND SGBOT_PCL_COMPONENTS kdtree registration)
endif()
find_package(PCL 1.12 REQUIRED COMPONENTS ${SGBOT_PCL_COMPONENTS})
if(SGBOT_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()
if(SGBOT_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
