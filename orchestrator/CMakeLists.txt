# vorloop::orchestrator: the barrier loop (closed_loop.cpp: participants advance, then the TFs,
# then the observers), the participants (launchers and links), the TF plugin chain, checkpoints,
# and the experiments' observers (experiments/).
add_library(vorloop_orchestrator STATIC
  trial_metrics.cpp
  experiment_config.cpp
  participants.cpp
  attach.cpp
  tf_chain.cpp
  hot_swap.cpp
  control.cpp
  checkpoint.cpp
  run_recorder.cpp
  experiments/experiments.cpp
  experiments/rvor.cpp
  experiments/tracking.cpp
  recording/recorder.cpp
  recording/run_recording.cpp
  recording/tools.cpp
  replay.cpp
  replay_publish.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/recording/idl_texts.cpp
  closed_loop.cpp
  teardown_watchdog.cpp
  ssh_launcher.cpp)
add_library(vorloop::orchestrator ALIAS vorloop_orchestrator)
# The recording's schemas: the IDL texts of idl/, embedded at build time.
set(vl_idl_texts ${CMAKE_CURRENT_BINARY_DIR}/recording/idl_texts.cpp)
add_custom_command(
  OUTPUT ${vl_idl_texts}
  COMMAND ${CMAKE_COMMAND} -DOUT=${vl_idl_texts}
          -DVORLOOP_IDL=${PROJECT_SOURCE_DIR}/idl/vorloop_msgs.idl
          -DROS2_IDL=${PROJECT_SOURCE_DIR}/idl/ros2/ros2_msgs.idl
          -P ${CMAKE_CURRENT_SOURCE_DIR}/recording/embed_idl.cmake
  DEPENDS ${PROJECT_SOURCE_DIR}/idl/vorloop_msgs.idl
          ${PROJECT_SOURCE_DIR}/idl/ros2/ros2_msgs.idl
          ${CMAKE_CURRENT_SOURCE_DIR}/recording/embed_idl.cmake
  COMMENT "embedding idl/*.idl as the recording's schemas"
  VERBATIM)
target_include_directories(vorloop_orchestrator PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vorloop_orchestrator
  PUBLIC vorloop::common vorloop::msgs vorloop::transport vorloop::tf vorloop::tf_host
         vorloop::brain_service vorloop::body_service vorloop::mcap nlohmann_json::nlohmann_json
  PRIVATE vorloop::build_flags)

add_executable(orchestrator main.cpp control_cli.cpp)
target_link_libraries(orchestrator PRIVATE vorloop::orchestrator vorloop::build_flags)
target_compile_definitions(orchestrator PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The orchestrator starts these two and loads these plugins: build them with it.
add_dependencies(orchestrator brain_server body_server vl_tf_head_twist vl_tf_sensory_activity
                 vl_tf_error_activity vl_tf_eye_twist)
