# Body engine tests (docs/model.md §7, Appendix B.4) and the bench_body benchmark.
set(_body_test_defs VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

vl_add_gtest(body_reference_tests SOURCES test_reference.cpp LIBS vorloop::body vorloop::tf
             LABELS "unit;fast" TIMEOUT 120)
target_compile_definitions(body_reference_tests PRIVATE ${_body_test_defs})

vl_add_gtest(body_tests SOURCES test_urdf.cpp test_plant.cpp LIBS vorloop::body vorloop::tf vorloop::test_alloc_counter LABELS "unit;fast" TIMEOUT 60)
target_compile_definitions(body_tests PRIVATE ${_body_test_defs})

# Checkpoint/resume of BodyService: bit-identical continuation and refused states.
vl_add_gtest(body_state_tests SOURCES test_state.cpp LIBS vorloop::body_service LABELS "unit;fast"
             TIMEOUT 60)
target_compile_definitions(body_state_tests PRIVATE ${_body_test_defs})

vl_add_gtest(body_offline_tests SOURCES test_offline.cpp LIBS vorloop::body_offline
             LABELS "unit;fast" TIMEOUT 60)
target_compile_definitions(body_offline_tests PRIVATE ${_body_test_defs})

if(VL_BUILD_BENCHMARKS)
  add_executable(bench_body bench_body.cpp)
  target_link_libraries(bench_body PRIVATE vorloop::body vorloop::tf benchmark::benchmark vorloop::build_flags)
  target_compile_definitions(bench_body PRIVATE ${_body_test_defs})
  add_test(NAME bench_body_smoke COMMAND bench_body --benchmark_min_time=0.01)
  set_tests_properties(bench_body_smoke PROPERTIES LABELS "bench" TIMEOUT 60)
endif()
