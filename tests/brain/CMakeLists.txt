# tests/brain: the engine core (neurons, network, devices, config, CLI). The plasticity rules have
# their own suite in tests/brain/plasticity/.
add_subdirectory(plasticity)

if(VL_BUILD_TESTS)
  vl_add_gtest(brain_neurons_test SOURCES neurons_test.cpp LIBS vorloop::brain
               LABELS "unit;fast" TIMEOUT 120)
  target_compile_definitions(brain_neurons_test PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

if(VL_BUILD_TESTS)
  vl_add_gtest(brain_network_test SOURCES network_test.cpp LIBS vorloop::brain
               LABELS "unit;fast" TIMEOUT 120)
  target_compile_definitions(brain_network_test PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  vl_add_gtest(brain_huge_pages_test SOURCES huge_pages_test.cpp LIBS vorloop::brain
               LABELS "unit;fast" TIMEOUT 30)
  vl_add_gtest(brain_system_test SOURCES system_test.cpp
               LIBS vorloop::brain vorloop::test_alloc_counter LABELS "slow" TIMEOUT 300)
  target_compile_definitions(brain_system_test PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # Save/restore of the brain's state (Network and BrainService): bit-identical continuation.
  vl_add_gtest(brain_state_test SOURCES state_test.cpp LIBS vorloop::brain vorloop::brain_service
               LABELS "unit;fast" TIMEOUT 120)
  target_compile_definitions(brain_state_test PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

if(VL_BUILD_BENCHMARKS)
  add_executable(bench_brain bench_brain.cpp)
  target_link_libraries(bench_brain PRIVATE vorloop::brain vorloop::brain_offline benchmark::benchmark
                                            vorloop::build_flags)
  target_compile_definitions(bench_brain PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(VL_BUILD_TESTS)
    add_test(NAME bench_brain_smoke COMMAND bench_brain --benchmark_filter=OpenLoopVor/1/)
    set_tests_properties(bench_brain_smoke PROPERTIES LABELS "bench" TIMEOUT 120)
  endif()
endif()

if(VL_BUILD_TESTS)
  vl_add_gtest(brain_offline_test SOURCES offline_test.cpp
               LIBS vorloop::brain_offline nlohmann_json::nlohmann_json LABELS "unit;fast" TIMEOUT 60)
  target_compile_definitions(brain_offline_test PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
