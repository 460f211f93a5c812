cmake_minimum_required(VERSION 3.18...3.31)
project(sgbot VERSION 0.1.0 LANGUAGES CXX)

# Options. The Python build (scikit-build-core) turns on SGBOT_BUILD_PYTHON; a plain CMake build
# builds the C++ library with its tests and benchmarks and needs no Python at all.
option(SGBOT_BUILD_PYTHON "Build the sgbot._core extension (pybind11)" OFF)
option(SGBOT_BUILD_TESTS "Build the C++ GoogleTest suite" OFF)
option(SGBOT_BUILD_BENCHMARKS "Build the Google Benchmark micro-benchmarks (with PCL's ICP beside ours)" OFF)
option(SGBOT_WERROR "Treat compiler warnings as errors (CI sets this)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_POSITION_INDEPENDENT_CODE ON)  # the static core goes into the Python extension
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(SgbotCompilerOptions)
include(SgbotDependencies)

add_subdirectory(cpp)

if(SGBOT_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()

if(SGBOT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()

if(SGBOT_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
