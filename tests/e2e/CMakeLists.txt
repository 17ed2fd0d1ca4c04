# End-to-end tests: the orchestrator binary with real server processes over real Fast DDS.
vorloop_add_tf_plugin(vl_tf_test_wrong_port_type SOURCES wrong_port_type_plugin.c)

foreach(t closed_loop learning checkpoint control)
  if(t STREQUAL "learning")
    set(labels "e2e;slow")
    set(timeout 900)
  else()
    set(labels "e2e")
    set(timeout 300)
  endif()
  vl_add_gtest(e2e_${t}_tests SOURCES test_${t}.cpp LIBS vorloop::transport nlohmann_json::nlohmann_json
               LABELS "${labels}" TIMEOUT ${timeout})
  # One e2e run at a time: each is three processes on a 2-core machine, and the kill test times
  # how fast a death is noticed.
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/e2e_${t}_lock.cmake)
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/e2e_${t}_lock.cmake
       "set_tests_properties(\${e2e_${t}_tests_TESTS} PROPERTIES RESOURCE_LOCK e2e)\n")
  add_dependencies(e2e_${t}_tests orchestrator vl_tf_test_wrong_port_type vl_tf_test_c_echo_bad_abi)
  target_compile_definitions(e2e_${t}_tests PRIVATE
    VL_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
    VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    VL_WRONG_PORT_PLUGIN="$<TARGET_FILE:vl_tf_test_wrong_port_type>"
    VL_BAD_ABI_PLUGIN="$<TARGET_FILE:vl_tf_test_c_echo_bad_abi>")
endforeach()
# The control test checks cmd_head against the head_twist formula of vorloop::tf.
target_link_libraries(e2e_control_tests PRIVATE vorloop::tf)
