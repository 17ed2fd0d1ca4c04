# End-to-end tests: the orchestrator binary with real server processes over real Fast DDS.
vorloop_add_tf_plugin(vl_tf_test_wrong_port_type SOURCES wrong_port_type_plugin.c)
# A rebuild of eye_twist for the --watch-plugins test (test_control.cpp): the same code, another
# file whose bytes (its soname) and so its SHA-256 differ from the original's.
vorloop_add_tf_plugin(vl_tf_test_eye_twist_rebuild
                      SOURCES ${PROJECT_SOURCE_DIR}/transfer_functions/plugins/eye_twist.cpp)
target_link_libraries(vl_tf_test_eye_twist_rebuild PRIVATE vorloop::tf vorloop::build_flags)
target_link_options(vl_tf_test_eye_twist_rebuild PRIVATE "LINKER:-soname,libvl_tf_eye_twist_rebuild.so")

# A DDS participant outside the run that tries to read and write its topics (test_security.cpp).
add_executable(vl_test_rogue_participant rogue_participant.cpp)
target_link_libraries(vl_test_rogue_participant PRIVATE vorloop::transport vorloop::build_flags
                                                        nlohmann_json::nlohmann_json)

foreach(t closed_loop learning checkpoint security faults recording control replay attach
          netns_attach netns_ssh discovery_server)
  if(t STREQUAL "learning")
    set(labels "e2e;slow")
    set(timeout 900)
  elseif(t STREQUAL "attach" OR t STREQUAL "netns_attach" OR t STREQUAL "netns_ssh")
    set(labels "e2e;dds")
    set(timeout 300)
  else()
    set(labels "e2e")
    set(timeout 300)
  endif()
  vl_add_gtest(e2e_${t}_tests SOURCES test_${t}.cpp LIBS vorloop::transport vorloop::orchestrator nlohmann_json::nlohmann_json
               LABELS "${labels}" TIMEOUT ${timeout})
  # One e2e run at a time: each is three processes on a 2-core machine, and the kill test times
  # how fast a death is noticed.
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/e2e_${t}_lock.cmake)
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/e2e_${t}_lock.cmake
       "set_tests_properties(\${e2e_${t}_tests_TESTS} PROPERTIES RESOURCE_LOCK e2e "
       "DEPENDS dds_shm_leftovers)\n")
  add_dependencies(e2e_${t}_tests orchestrator vl_tf_test_wrong_port_type vl_tf_test_c_echo_bad_abi
                   vl_test_rogue_participant)
  target_compile_definitions(e2e_${t}_tests PRIVATE
    VL_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
    VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    VL_WRONG_PORT_PLUGIN="$<TARGET_FILE:vl_tf_test_wrong_port_type>"
    VL_BAD_ABI_PLUGIN="$<TARGET_FILE:vl_tf_test_c_echo_bad_abi>")
endforeach()

# Issue 9 test 1 with the full 60 trials (the normal suite runs 10): label slow.
add_test(NAME e2e_netns_attach_60_trials
         COMMAND e2e_netns_attach_tests --gtest_filter=NetnsAttach.UdpAcrossThreeHostsEqualsTheLocalShmRun)
set_tests_properties(e2e_netns_attach_60_trials PROPERTIES LABELS "e2e;dds;slow" TIMEOUT 900
                     ENVIRONMENT VL_NETNS_TRIALS=60 RESOURCE_LOCK e2e)

# The interop test's outside tool: a Cyclone DDS C program whose types Cyclone's idlc generates
# from our IDL (the ROS 2 types renamed to ROS 2's DDS names, as rosidl does). Debian packages
# cyclonedds-dev and cyclonedds-tools (scripts/bootstrap.sh installs them, so CI always has them);
# without them the test is not built and configure says so.
find_package(CycloneDDS CONFIG QUIET)
find_program(VL_IDLC idlc)
if(CycloneDDS_FOUND AND VL_IDLC)
  set(gen ${CMAKE_CURRENT_BINARY_DIR}/cyclone_gen)
  add_custom_command(
    OUTPUT ${gen}/ros2_msgs_dds.idl
    COMMAND ${CMAKE_COMMAND} -E make_directory ${gen}
    COMMAND ${CMAKE_COMMAND} -DIN=${PROJECT_SOURCE_DIR}/idl/ros2/ros2_msgs.idl
            -DOUT=${gen}/ros2_msgs_dds.idl -P ${CMAKE_CURRENT_SOURCE_DIR}/ros2_dds_names.cmake
    DEPENDS ${PROJECT_SOURCE_DIR}/idl/ros2/ros2_msgs.idl ${CMAKE_CURRENT_SOURCE_DIR}/ros2_dds_names.cmake
    VERBATIM)
  add_custom_command(
    OUTPUT ${gen}/ros2_msgs_dds.c ${gen}/ros2_msgs_dds.h
    COMMAND ${VL_IDLC} -x final -o ${gen} ${gen}/ros2_msgs_dds.idl
    DEPENDS ${gen}/ros2_msgs_dds.idl
    COMMENT "idlc (Cyclone) ros2_msgs_dds.idl" VERBATIM)
  add_custom_command(
    OUTPUT ${gen}/vorloop_msgs.c ${gen}/vorloop_msgs.h
    COMMAND ${CMAKE_COMMAND} -E make_directory ${gen}
    COMMAND ${VL_IDLC} -o ${gen} ${PROJECT_SOURCE_DIR}/idl/vorloop_msgs.idl
    DEPENDS ${PROJECT_SOURCE_DIR}/idl/vorloop_msgs.idl
    COMMENT "idlc (Cyclone) vorloop_msgs.idl" VERBATIM)
  add_executable(vl_cyclone_observer cyclone_observer.c ${gen}/ros2_msgs_dds.c ${gen}/vorloop_msgs.c)
  target_include_directories(vl_cyclone_observer PRIVATE ${gen})
  target_link_libraries(vl_cyclone_observer PRIVATE CycloneDDS::ddsc)

  vl_add_gtest(e2e_interop_tests SOURCES test_interop.cpp LIBS vorloop::transport nlohmann_json::nlohmann_json
               LABELS "e2e" TIMEOUT 420)
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/e2e_interop_lock.cmake)
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/e2e_interop_lock.cmake
       "set_tests_properties(\${e2e_interop_tests_TESTS} PROPERTIES RESOURCE_LOCK e2e "
       "DEPENDS dds_shm_leftovers)\n")
  add_dependencies(e2e_interop_tests orchestrator vl_cyclone_observer)
  target_compile_definitions(e2e_interop_tests PRIVATE
    VL_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}" VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
else()
  message(STATUS "Cyclone DDS (cyclonedds-dev, cyclonedds-tools) not found: e2e_interop_tests not built")
endif()
# Independent readers of a recording (npm: @mcap/core, @foxglove/omgidl-serialization) with
# Debian's nodejs: the packages are installed once into the build tree (needs the npm registry).
add_test(NAME e2e_foreign_readers
         COMMAND ${CMAKE_COMMAND} -DORCHESTRATOR=$<TARGET_FILE:orchestrator>
                 -DCONFIG=${PROJECT_SOURCE_DIR}/configs/experiments/rvor.yaml
                 -DJS_SRC=${CMAKE_CURRENT_SOURCE_DIR}/js -DWORK=${CMAKE_CURRENT_BINARY_DIR}/js
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/js/run_foreign_readers.cmake)
set_tests_properties(e2e_foreign_readers PROPERTIES LABELS "e2e" TIMEOUT 600 RESOURCE_LOCK e2e
                     DEPENDS dds_shm_leftovers)
# The control test checks cmd_head against the head_twist formula of vorloop::tf.
target_link_libraries(e2e_control_tests PRIVATE vorloop::tf)
add_dependencies(e2e_control_tests vl_tf_test_eye_twist_rebuild)
target_compile_definitions(e2e_control_tests PRIVATE
  VL_EYE_TWIST_REBUILD="$<TARGET_FILE:vl_tf_test_eye_twist_rebuild>")
# The replay test swaps eye_twist for a variant build (eye_twist plus a bias) and back.
vorloop_add_tf_plugin(vl_tf_test_eye_twist_variant SOURCES eye_twist_variant_plugin.cpp)
target_link_libraries(vl_tf_test_eye_twist_variant PRIVATE vorloop::tf vorloop::build_flags)
add_dependencies(e2e_replay_tests vl_tf_test_eye_twist_variant)
# The 60-trial determinism replay takes minutes on the shared 2-core machine (docs/recording.md):
# label "slow" (still run by scripts/test.sh), its own timeout.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/e2e_replay_slow.cmake
     "set_tests_properties(ReplayDeterminism.SixtyTrialsReplayAsBodyBrainAndTfsWithNoMismatches "
     "PROPERTIES LABELS \"e2e;slow\" TIMEOUT 1500)\n")
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/e2e_replay_slow.cmake)
target_compile_definitions(e2e_replay_tests PRIVATE
  VL_EYE_VARIANT_PLUGIN="$<TARGET_FILE:vl_tf_test_eye_twist_variant>")

# The ssh launcher against a real sshd in a network namespace (root, `ip netns`, Debian
# openssh-server; skips otherwise) and the Discovery Server run (fastdds-tools).
vl_add_gtest(e2e_ssh_launcher_tests SOURCES test_ssh_launcher.cpp
             LIBS vorloop::transport vorloop::orchestrator LABELS "e2e" TIMEOUT 120)
add_dependencies(e2e_ssh_launcher_tests brain_server transport_test_peer)
target_compile_definitions(e2e_ssh_launcher_tests PRIVATE
  VL_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
  VL_TEST_PEER="$<TARGET_FILE:transport_test_peer>")
