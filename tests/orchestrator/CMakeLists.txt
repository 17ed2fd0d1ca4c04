# Unit tests of the orchestrator: trial metrics, the loop over fake participants, the TF chain's
# binding, the run recorder and the trial accumulator across a checkpoint, the experiment config's
# participants, checkpoint directories. Fast: no DDS, no processes, no brain or body engine.
vl_add_gtest(orchestrator_tests
             SOURCES test_trial_metrics.cpp test_loop.cpp test_tf_chain.cpp test_run_recorder.cpp
                     test_experiment_config.cpp test_checkpoint.cpp test_recording.cpp
                     test_hot_swap.cpp test_replay_swaps.cpp test_teardown_watchdog.cpp
             LIBS vorloop::orchestrator LABELS "unit;fast" TIMEOUT 60)
# Real plugins: the C test plugins of tests/transfer_functions (c_echo: TF ABI 1.0, no
# extensions; c_accumulator: with state) and the four r-VOR plugins.
set(vl_orchestrator_test_plugins vl_tf_test_c_echo vl_tf_test_c_echo_fail vl_tf_test_c_accumulator
    vl_tf_head_twist vl_tf_sensory_activity vl_tf_error_activity vl_tf_eye_twist
    vl_tf_test_no_entry vl_tf_test_c_echo_bad_abi vl_tf_test_wrong_port_type)
# The hot-swap tests swap in these: a new version and one broken plugin per refusal.
foreach(variant v2 segv_step fpe_step step_error create_fail other_state)
  list(APPEND vl_orchestrator_test_plugins vl_tf_test_c_accumulator_${variant})
  string(TOUPPER ${variant} upper)
  target_compile_definitions(orchestrator_tests PRIVATE
    VL_TF_C_ACCUMULATOR_${upper}_PLUGIN="$<TARGET_FILE:vl_tf_test_c_accumulator_${variant}>")
endforeach()
add_dependencies(orchestrator_tests ${vl_orchestrator_test_plugins})
target_compile_definitions(orchestrator_tests PRIVATE
  VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  VL_TF_C_ECHO_PLUGIN="$<TARGET_FILE:vl_tf_test_c_echo>"
  VL_TF_C_ECHO_FAIL_PLUGIN="$<TARGET_FILE:vl_tf_test_c_echo_fail>"
  VL_TF_C_ACCUMULATOR_PLUGIN="$<TARGET_FILE:vl_tf_test_c_accumulator>"
  VL_TF_NO_ENTRY_LIBRARY="$<TARGET_FILE:vl_tf_test_no_entry>"
  VL_TF_C_BAD_ABI_PLUGIN="$<TARGET_FILE:vl_tf_test_c_echo_bad_abi>"
  VL_TF_WRONG_PORT_PLUGIN="$<TARGET_FILE:vl_tf_test_wrong_port_type>"
  VL_TF_PLUGIN_head_twist="$<TARGET_FILE:vl_tf_head_twist>"
  VL_TF_PLUGIN_sensory_activity="$<TARGET_FILE:vl_tf_sensory_activity>"
  VL_TF_PLUGIN_error_activity="$<TARGET_FILE:vl_tf_error_activity>"
  VL_TF_PLUGIN_eye_twist="$<TARGET_FILE:vl_tf_eye_twist>")
