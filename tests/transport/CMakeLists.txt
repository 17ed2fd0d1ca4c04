# tests/transport: unit tests (histogram, child processes, config) and multi-process lockstep
# tests over real Fast DDS. bench_barrier is a benchmark, not a test (ctest label "bench").
add_executable(transport_test_peer test_peer.cpp)
target_link_libraries(transport_test_peer PRIVATE vorloop::transport vorloop::build_flags)

vl_add_gtest(transport_unit_tests
  SOURCES test_histogram.cpp test_child_process.cpp test_transport_config.cpp
          test_shm_cleanup.cpp
  LIBS vorloop::transport
  LABELS "unit;fast"
  TIMEOUT 60)

vl_add_gtest(transport_lockstep_tests
  SOURCES test_lockstep.cpp
  LIBS vorloop::transport
  LABELS "slow;dds"
  TIMEOUT 90)
add_dependencies(transport_lockstep_tests transport_test_peer)

# Saving/restoring server state over DDS (checkpoint/resume) and Barrier::Send/Wait.
vl_add_gtest(transport_state_tests
  SOURCES test_state_ops.cpp
  LIBS vorloop::transport
  LABELS "slow;dds"
  TIMEOUT 120)
add_dependencies(transport_state_tests transport_test_peer)

# `fastdds shm clean` removes shared-memory segments and port files left in /dev/shm by crashed
# or killed DDS processes (the tests kill servers with SIGKILL); stale ones can make later
# participants fail to open their ports or fill /dev/shm. It runs once, as a ctest fixture before
# all DDS tests, never next to a running DDS test: cleaning while another process is creating its
# segments is not known to be safe (one segfault was seen while every test process cleaned at its
# start under ctest -j2).
find_program(VL_FASTDDS_CLI fastdds)
if(VL_FASTDDS_CLI)
  add_test(NAME transport_shm_clean COMMAND ${VL_FASTDDS_CLI} shm clean)
  set_tests_properties(transport_shm_clean PROPERTIES FIXTURES_SETUP vl_dds_shm_clean
                       LABELS "slow;dds" TIMEOUT 30 RUN_SERIAL TRUE)
endif()
# The lockstep tests are discovered at test time (gtest_discover_tests writes their names into
# transport_lockstep_tests_TESTS); this include file runs after that and adds the fixtures: the
# clean-up above, and the leftover check (tests/faults/CMakeLists.txt) for these and the netns
# tests.
set(vl_dds_fixtures vl_shm_leftovers)
if(VL_FASTDDS_CLI)
  list(APPEND vl_dds_fixtures vl_dds_shm_clean)
endif()
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/transport_dds_fixture.cmake
     "foreach(tests transport_lockstep_tests_TESTS transport_state_tests_TESTS)\n"
     "  if(\${tests})\n"
     "    set_tests_properties(\${\${tests}} PROPERTIES FIXTURES_REQUIRED \"${vl_dds_fixtures}\")\n"
     "  endif()\n"
     "endforeach()\n"
     "if(transport_netns_tests_TESTS)\n"
     "  set_tests_properties(\${transport_netns_tests_TESTS} PROPERTIES FIXTURES_REQUIRED vl_shm_leftovers)\n"
     "endif()\n")
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES
             ${CMAKE_CURRENT_BINARY_DIR}/transport_dds_fixture.cmake)
# The lockstep transport across three network namespaces (UDP with initial peers, no shared
# memory): needs root and `ip netns`, skips otherwise.
vl_add_gtest(transport_netns_tests
  SOURCES test_netns.cpp
  LIBS vorloop::transport
  LABELS "e2e;dds"
  TIMEOUT 120)
add_dependencies(transport_netns_tests transport_test_peer)

foreach(t transport_lockstep_tests transport_state_tests transport_netns_tests)
  target_compile_definitions(${t} PRIVATE VL_TEST_PEER="$<TARGET_FILE:transport_test_peer>")
endforeach()

if(VL_BUILD_BENCHMARKS)
  # A plain main printing JSON (it launches processes, which Google Benchmark does not model).
  add_executable(bench_barrier bench_barrier.cpp floor_peer.cpp)
  target_link_libraries(bench_barrier PRIVATE vorloop::transport vorloop::build_flags)
  add_dependencies(bench_barrier transport_test_peer)
  target_compile_definitions(bench_barrier PRIVATE
    VL_TEST_PEER="$<TARGET_FILE:transport_test_peer>")
  # Smoke run: it checks that the bench runs and reports (exit code 0 and its JSON result), not
  # the latency targets. Those depend on the machine's load: they are checked when the bench is
  # run as a benchmark (`bench_barrier --check-targets`: exit code 1 if missed), and the figures
  # are reported in docs/transport.md.
  add_test(NAME bench_barrier_smoke
           COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:bench_barrier>
                   "-DARGS=--profile shm --windows 200 --block 100" "-DEXPECT=\"floor_futex_rtt\":.*\"barrier_step\":"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_smoke.cmake)
  set_tests_properties(bench_barrier_smoke PROPERTIES LABELS "bench" TIMEOUT 60)
  # The floor under the barrier without DDS: UDP loopback, eventfd and futex ping-pong between
  # two processes (docs/transport.md, "Floor").
  add_executable(bench_floor bench_floor.cpp)
  target_link_libraries(bench_floor PRIVATE vorloop::build_flags)
  add_test(NAME bench_floor_smoke
           COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:bench_floor> "-DARGS=--rounds 500"
                   "-DEXPECT=\"mechanism\": \"futex\"" -P ${CMAKE_CURRENT_SOURCE_DIR}/run_smoke.cmake)
  set_tests_properties(bench_floor_smoke PROPERTIES LABELS "bench" TIMEOUT 60)
  # The bare round trip for each delivery Fast DDS offers on one host (reliable / best effort x
  # shared-memory transport / data sharing), with its own bounded message type (bench_ping.idl;
  # data sharing refuses unbounded types): docs/transport.md, "Delivery modes".
  set(vl_ping_dir ${CMAKE_CURRENT_BINARY_DIR}/gen/bench_ping)
  set(vl_ping_srcs ${vl_ping_dir}/bench_ping.cxx ${vl_ping_dir}/bench_pingPubSubTypes.cxx)
  add_custom_command(
    OUTPUT ${vl_ping_srcs} ${vl_ping_dir}/bench_ping.h ${vl_ping_dir}/bench_pingPubSubTypes.h
    COMMAND ${CMAKE_COMMAND} -E make_directory ${vl_ping_dir}
    COMMAND ${VL_FASTDDSGEN} -replace -d ${vl_ping_dir} ${CMAKE_CURRENT_SOURCE_DIR}/bench_ping.idl
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_ping.idl
    COMMENT "fastddsgen bench_ping.idl"
    VERBATIM)
  add_executable(bench_delivery bench_delivery.cpp floor_peer.cpp ${vl_ping_srcs})
  # Generated code is not ours: a SYSTEM include, as for vorloop::msgs.
  target_include_directories(bench_delivery SYSTEM PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/gen)
  target_link_libraries(bench_delivery PRIVATE vorloop::transport vorloop::build_flags)
  add_test(NAME bench_delivery_smoke
           COMMAND ${CMAKE_COMMAND} -DEXE=$<TARGET_FILE:bench_delivery>
                   "-DARGS=--windows 200 --block 100" "-DEXPECT=\"best_effort_datasharing_listener\":"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_smoke.cmake)
  set_tests_properties(bench_delivery_smoke PROPERTIES LABELS "bench" TIMEOUT 60)
endif()
