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

# `fastdds shm clean` removes shared-memory segments left by crashed processes (toolchain note
# §0 #18/#19). It runs once, as a ctest fixture before all lockstep tests, never next to a running
# DDS test: cleaning while another process is creating its segments is not known to be safe (one
# segfault was seen while every test process cleaned at its start under ctest -j2).
find_program(VL_FASTDDS_CLI fastdds)
if(VL_FASTDDS_CLI)
  add_test(NAME transport_shm_clean COMMAND ${VL_FASTDDS_CLI} shm clean)
  set_tests_properties(transport_shm_clean PROPERTIES FIXTURES_SETUP vl_dds_shm_clean
                       LABELS "slow;dds" TIMEOUT 30 RUN_SERIAL TRUE)
  # The lockstep tests are discovered at test time (gtest_discover_tests writes their names into
  # transport_lockstep_tests_TESTS); this include file runs after that and adds the fixture.
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/transport_dds_fixture.cmake
       "if(transport_lockstep_tests_TESTS)\n"
       "  set_tests_properties(\${transport_lockstep_tests_TESTS} PROPERTIES\n"
       "                       FIXTURES_REQUIRED vl_dds_shm_clean)\n"
       "endif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES
               ${CMAKE_CURRENT_BINARY_DIR}/transport_dds_fixture.cmake)
endif()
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
