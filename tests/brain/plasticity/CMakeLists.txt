# PF→PC and MF→VN plasticity: docs/model.md Appendix B.2 protocols, optimised == literal reference, state
# save/restore.
if(VL_BUILD_TESTS)
  vl_add_gtest(plasticity_tests
    SOURCES test_plasticity.cpp test_state.cpp
    LIBS vorloop::brain_plasticity vorloop::test_alloc_counter
    LABELS "unit;fast"
    TIMEOUT 60)
endif()

# Google Benchmark (not a test): time per synaptic event at r-VOR event counts.
if(VL_BUILD_BENCHMARKS)
  add_executable(bench_plasticity bench_plasticity.cpp)
  target_link_libraries(bench_plasticity PRIVATE vorloop::brain_plasticity benchmark::benchmark
                                                 vorloop::build_flags)
  add_test(NAME bench_plasticity_smoke COMMAND bench_plasticity --benchmark_filter=/1/)
  set_tests_properties(bench_plasticity_smoke PROPERTIES LABELS "bench" TIMEOUT 120)
endif()
