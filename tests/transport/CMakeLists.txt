# tests/transport: unit tests (histogram, child processes, config) and multi-process lockstep
# tests over real Fast DDS. bench_barrier is a benchmark, not a test (ctest label "bench").
add_executable(transport_test_peer test_peer.cpp)
target_link_libraries(transport_test_peer PRIVATE vorloop::transport vorloop::build_flags)

vl_add_gtest(transport_unit_tests
  SOURCES test_histogram.cpp test_child_process.cpp test_transport_config.cpp
  LIBS vorloop::transport
  LABELS "unit;fast"
  TIMEOUT 60)

vl_add_gtest(transport_lockstep_tests
  SOURCES test_lockstep.cpp
  LIBS vorloop::transport
  LABELS "slow;dds"
  TIMEOUT 90)
add_dependencies(transport_lockstep_tests transport_test_peer)
target_compile_definitions(transport_lockstep_tests PRIVATE
  VL_TEST_PEER="$<TARGET_FILE:transport_test_peer>")
