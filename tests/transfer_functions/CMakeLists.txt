# Transfer functions: the math (fast), the CDR views, the plugin host and the four VOR plugins.
vl_add_gtest(tf_math_tests SOURCES test_vor_tfs.cpp LIBS vorloop::tf LABELS "unit;fast" TIMEOUT 30)

# The CDR and plugin tests compare with the fastddsgen-generated types of idl/ (vorloop::msgs).
if(TARGET vorloop::msgs)
  vl_add_gtest(tf_msgs_cdr_tests SOURCES test_msgs_cdr.cpp LIBS vorloop::tf_host vorloop::msgs
               LABELS "unit;fast" TIMEOUT 30)
endif()

# Test plugins. The C ones are compiled as strict C99: this is the "ABI header compiles as C" check.
# c_echo is a TF ABI 1.0 plugin: its unchanged source is compiled against abi_v1/, a frozen copy of
# abi/vorloop_tf.h as it was in ABI 1.0, which proves that 1.0 plugins still load and run.
set(VL_TF_C_FLAGS -std=c99 -pedantic -Wall -Wextra $<$<BOOL:${VL_WERROR}>:-Werror>)
foreach(variant c_echo c_echo_bad_abi c_echo_fail)
  vorloop_add_tf_plugin(vl_tf_test_${variant} SOURCES c_echo_plugin.c)
  target_compile_options(vl_tf_test_${variant} PRIVATE ${VL_TF_C_FLAGS})
  set_target_properties(vl_tf_test_${variant} PROPERTIES C_EXTENSIONS OFF)
  target_include_directories(vl_tf_test_${variant} BEFORE PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/abi_v1)
endforeach()
target_compile_definitions(vl_tf_test_c_echo_bad_abi PRIVATE TEST_ABI_VERSION=99u)
target_compile_definitions(vl_tf_test_c_echo_fail PRIVATE TEST_FAIL_AT_WINDOW=2u)
vorloop_add_tf_plugin(vl_tf_test_throwing SOURCES throwing_plugin.cpp)
target_link_libraries(vl_tf_test_throwing PRIVATE vorloop::build_flags)
add_library(vl_tf_test_no_entry SHARED no_entry.c)
# ABI 1.1 test plugins with state: c_accumulator (C, raw ABI; variants that break one table rule
# each) and stateful_filter (C++ SDK).
foreach(variant c_accumulator c_accumulator_short_table c_accumulator_future_minor
        c_accumulator_both c_accumulator_null_load)
  vorloop_add_tf_plugin(vl_tf_test_${variant} SOURCES c_accumulator_plugin.c)
  target_compile_options(vl_tf_test_${variant} PRIVATE ${VL_TF_C_FLAGS})
  set_target_properties(vl_tf_test_${variant} PROPERTIES C_EXTENSIONS OFF)
endforeach()
target_compile_definitions(vl_tf_test_c_accumulator_short_table PRIVATE TEST_SHORT_TABLE)
target_compile_definitions(vl_tf_test_c_accumulator_future_minor PRIVATE TEST_FUTURE_MINOR)
target_compile_definitions(vl_tf_test_c_accumulator_both PRIVATE TEST_BOTH)
target_compile_definitions(vl_tf_test_c_accumulator_null_load PRIVATE TEST_NULL_LOAD)
# Hot-swap variants (tests/orchestrator/test_hot_swap.cpp).
foreach(variant v2 segv_step fpe_step step_error create_fail other_state)
  vorloop_add_tf_plugin(vl_tf_test_c_accumulator_${variant} SOURCES c_accumulator_plugin.c)
  target_compile_options(vl_tf_test_c_accumulator_${variant} PRIVATE ${VL_TF_C_FLAGS})
  set_target_properties(vl_tf_test_c_accumulator_${variant} PROPERTIES C_EXTENSIONS OFF)
endforeach()
target_compile_definitions(vl_tf_test_c_accumulator_v2 PRIVATE TEST_COUNT_OFFSET=1000u)
target_compile_definitions(vl_tf_test_c_accumulator_segv_step PRIVATE TEST_SEGV_STEP)
target_compile_definitions(vl_tf_test_c_accumulator_fpe_step PRIVATE TEST_FPE_STEP)
target_compile_definitions(vl_tf_test_c_accumulator_step_error PRIVATE TEST_STEP_ERROR)
target_compile_definitions(vl_tf_test_c_accumulator_create_fail PRIVATE TEST_CREATE_FAIL)
target_compile_definitions(vl_tf_test_c_accumulator_other_state PRIVATE TEST_OTHER_STATE)
vorloop_add_tf_plugin(vl_tf_test_stateful_filter SOURCES stateful_filter_plugin.cpp)
target_link_libraries(vl_tf_test_stateful_filter PRIVATE vorloop::build_flags)

if(TARGET vorloop::msgs)
  vl_add_gtest(tf_plugin_tests SOURCES test_plugin_host.cpp test_vor_plugins.cpp test_plugin_state.cpp
               LIBS vorloop::tf_host vorloop::tf vorloop::msgs LABELS "unit;fast" TIMEOUT 60)
  # Own binary: it replaces the global operator new to count allocations.
  vl_add_gtest(tf_step_alloc_tests SOURCES test_step_no_alloc.cpp
               LIBS vorloop::tf_host vorloop::msgs vorloop::test_alloc_counter LABELS "unit" TIMEOUT 60)
  set(vl_tf_test_plugins vl_tf_test_c_echo vl_tf_test_c_echo_bad_abi vl_tf_test_c_echo_fail
      vl_tf_test_throwing vl_tf_test_no_entry vl_tf_velocity_reflex vl_tf_head_twist
      vl_tf_sensory_activity vl_tf_error_activity vl_tf_eye_twist vl_tf_test_c_accumulator
      vl_tf_test_c_accumulator_short_table vl_tf_test_c_accumulator_future_minor
      vl_tf_test_c_accumulator_both vl_tf_test_c_accumulator_null_load vl_tf_test_stateful_filter)
  foreach(t tf_plugin_tests tf_step_alloc_tests)
    add_dependencies(${t} ${vl_tf_test_plugins})
    target_compile_definitions(${t} PRIVATE
      VL_TF_EXAMPLE_PLUGIN="$<TARGET_FILE:vl_tf_velocity_reflex>"
      VL_TF_C_ECHO_PLUGIN="$<TARGET_FILE:vl_tf_test_c_echo>"
      VL_TF_C_BAD_ABI_PLUGIN="$<TARGET_FILE:vl_tf_test_c_echo_bad_abi>"
      VL_TF_C_FAIL_PLUGIN="$<TARGET_FILE:vl_tf_test_c_echo_fail>"
      VL_TF_THROWING_PLUGIN="$<TARGET_FILE:vl_tf_test_throwing>"
      VL_TF_NO_ENTRY_LIBRARY="$<TARGET_FILE:vl_tf_test_no_entry>"
      VL_TF_C_ACCUMULATOR_PLUGIN="$<TARGET_FILE:vl_tf_test_c_accumulator>"
      VL_TF_C_ACCUMULATOR_SHORT_TABLE_PLUGIN="$<TARGET_FILE:vl_tf_test_c_accumulator_short_table>"
      VL_TF_C_ACCUMULATOR_FUTURE_MINOR_PLUGIN="$<TARGET_FILE:vl_tf_test_c_accumulator_future_minor>"
      VL_TF_C_ACCUMULATOR_BOTH_PLUGIN="$<TARGET_FILE:vl_tf_test_c_accumulator_both>"
      VL_TF_C_ACCUMULATOR_NULL_LOAD_PLUGIN="$<TARGET_FILE:vl_tf_test_c_accumulator_null_load>"
      VL_TF_STATEFUL_FILTER_PLUGIN="$<TARGET_FILE:vl_tf_test_stateful_filter>"
      VL_TF_PLUGIN_head_twist="$<TARGET_FILE:vl_tf_head_twist>"
      VL_TF_PLUGIN_sensory_activity="$<TARGET_FILE:vl_tf_sensory_activity>"
      VL_TF_PLUGIN_error_activity="$<TARGET_FILE:vl_tf_error_activity>"
      VL_TF_PLUGIN_eye_twist="$<TARGET_FILE:vl_tf_eye_twist>")
  endforeach()
endif()

# Every plugin exports vl_tf_entry and nothing else (no STB_GNU_UNIQUE 'u' symbols either).
find_program(VL_NM nm)
if(VL_NM)
  set(vl_tf_exported_plugins vl_tf_test_c_echo vl_tf_test_throwing vl_tf_velocity_reflex
      vl_tf_test_c_accumulator vl_tf_test_stateful_filter
      vl_tf_head_twist vl_tf_sensory_activity vl_tf_error_activity vl_tf_eye_twist)
  set(vl_tf_plugin_files)
  foreach(t ${vl_tf_exported_plugins})
    list(APPEND vl_tf_plugin_files $<TARGET_FILE:${t}>)
  endforeach()
  add_test(NAME tf_plugins_export_only_the_entry
           COMMAND ${CMAKE_COMMAND} -DNM=${VL_NM} "-DFILES=${vl_tf_plugin_files}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/check_plugin_exports.cmake)
  set_tests_properties(tf_plugins_export_only_the_entry PROPERTIES LABELS "unit;fast" TIMEOUT 30)
endif()

# The example plugin builds out of tree against the installed SDK (install, then build-and-test).
set(vl_tf_sdk_prefix ${CMAKE_CURRENT_BINARY_DIR}/sdk-install)
add_test(NAME tf_sdk_install
         COMMAND ${CMAKE_COMMAND} --install ${PROJECT_BINARY_DIR} --component tf_sdk
                 --prefix ${vl_tf_sdk_prefix})
set_tests_properties(tf_sdk_install PROPERTIES FIXTURES_SETUP tf_sdk LABELS "slow" TIMEOUT 60)
add_test(NAME tf_example_out_of_tree
         COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test
                 ${PROJECT_SOURCE_DIR}/transfer_functions/examples/velocity_reflex
                 ${CMAKE_CURRENT_BINARY_DIR}/example-out-of-tree
                 --build-generator ${CMAKE_GENERATOR}
                 --build-options -DCMAKE_PREFIX_PATH=${vl_tf_sdk_prefix} -DCMAKE_BUILD_TYPE=Release
                 --test-command ${CMAKE_COMMAND} -DNM=${VL_NM}
                   -DFILES=${CMAKE_CURRENT_BINARY_DIR}/example-out-of-tree/libvl_tf_velocity_reflex.so
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/check_plugin_exports.cmake)
set_tests_properties(tf_example_out_of_tree PROPERTIES FIXTURES_REQUIRED tf_sdk LABELS "slow" TIMEOUT 300)

# Benchmark (not a test): per-window cost of the math and of each plugin's Step.
if(VL_BUILD_BENCHMARKS AND TARGET vorloop::msgs)
  add_executable(tf_bench bench_tf.cpp)
  target_link_libraries(tf_bench PRIVATE vorloop::tf_host vorloop::tf vorloop::msgs benchmark::benchmark
                                         vorloop::build_flags)
  add_dependencies(tf_bench vl_tf_head_twist vl_tf_sensory_activity vl_tf_error_activity vl_tf_eye_twist)
  target_compile_definitions(tf_bench PRIVATE
    VL_TF_PLUGIN_head_twist="$<TARGET_FILE:vl_tf_head_twist>"
    VL_TF_PLUGIN_sensory_activity="$<TARGET_FILE:vl_tf_sensory_activity>"
    VL_TF_PLUGIN_error_activity="$<TARGET_FILE:vl_tf_error_activity>"
    VL_TF_PLUGIN_eye_twist="$<TARGET_FILE:vl_tf_eye_twist>")
  add_test(NAME tf_bench_smoke COMMAND tf_bench --benchmark_min_time=0.01)
  set_tests_properties(tf_bench_smoke PROPERTIES LABELS "bench" TIMEOUT 60)
endif()
