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

if(VL_BUILD_BENCHMARKS)
  # A plain main printing JSON (it launches processes, which Google Benchmark does not model).
  add_executable(bench_barrier bench_barrier.cpp)
  target_link_libraries(bench_barrier PRIVATE vorloop::transport vorloop::build_flags)
  add_dependencies(bench_barrier transport_test_peer)
  target_compile_definitions(bench_barrier PRIVATE
    VL_TEST_PEER="$<TARGET_FILE:transport_test_peer>")
  # Smoke run only (it checks that the bench works, not the targets: exit code 1 = targets
  # missed is accepted, 2 = the bench itself failed).
  add_test(NAME bench_barrier_smoke COMMAND bench_barrier --profile shm --windows 200 --block 100)
  set_tests_properties(bench_barrier_smoke PROPERTIES LABELS "bench" TIMEOUT 60
                       SKIP_RETURN_CODE 1)
endif()
