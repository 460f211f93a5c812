include(GoogleTest)
add_executable(sgbot_tests
  test_bucket_grid.cpp
  test_kdtree.cpp
  test_filters.cpp
  test_backproject.cpp
  test_match.cpp
  test_occupancy.cpp
  test_collision.cpp
  test_layout.cpp
  test_segment.cpp
  test_grasp.cpp
)
target_link_libraries(sgbot_tests PRIVATE sgbot::core GTest::gtest_main)
sgbot_target_options(sgbot_tests)
gtest_discover_tests(sgbot_tests DISCOVERY_TIMEOUT 60)
