# Micro-benchmarks (Google Benchmark), one per kernel, with PCL's IterativeClosestPoint beside our ICP.
# PCL lives only here: the library itself does not need it.
add_executable(sgbot_bench bench_kernels.cpp bench_pcl.cpp fixtures.cpp)
target_link_libraries(sgbot_bench PRIVATE sgbot::core benchmark::benchmark_main
                      pcl_common pcl_kdtree pcl_search pcl_registration)
target_compile_definitions(sgbot_bench PRIVATE ${PCL_DEFINITIONS})
sgbot_target_options(sgbot_bench)

# Runs PCL's ICP and ours on the cases written by benchmarks/bench_match.py (same data as the Python
# libraries get), so all four tools are compared on identical inputs.
add_executable(sgbot_bench_cases bench_cases.cpp)
target_link_libraries(sgbot_bench_cases PRIVATE sgbot::core pcl_common pcl_kdtree pcl_search pcl_registration)
target_compile_definitions(sgbot_bench_cases PRIVATE ${PCL_DEFINITIONS})
sgbot_target_options(sgbot_bench_cases)

# GCC 12 reports a false -Warray-bounds inside Eigen's Umeyama as instantiated by PCL's registration
# headers (third-party code, not ours); keep -Werror for everything else.
foreach(target sgbot_bench sgbot_bench_cases)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(${target} PRIVATE -Wno-array-bounds)
  endif()
endforeach()
