# Fuzz targets (tests/fuzz/README.md). One source per target defines LLVMFuzzerTestOneInput:
#   VL_FUZZ=ON (clang, scripts/fuzz.sh): fuzz_<target>, a libFuzzer executable with ASan + UBSan;
#   otherwise (the normal g++ build): fuzz_replay_<target>, which replays corpus/<target>/ (the
#   seeds and every crasher found so far) through the same entry point, as a ctest test.
set(vl_fuzz_targets brain_config body_config experiment_config urdf body_commands_csv
                    brain_rates_csv brain_spikes_csv tf_ports mcap_reader)
set(vl_fuzz_libs_brain_config vorloop::brain)
set(vl_fuzz_libs_body_config vorloop::body)
set(vl_fuzz_libs_experiment_config vorloop::common)
set(vl_fuzz_srcs_experiment_config ${PROJECT_SOURCE_DIR}/orchestrator/experiment_config.cpp
                                   ${PROJECT_SOURCE_DIR}/common/transport/cpu_placement.cpp)
set(vl_fuzz_libs_urdf vorloop::body)
set(vl_fuzz_libs_body_commands_csv vorloop::body_offline)
set(vl_fuzz_libs_brain_rates_csv vorloop::brain_offline)
set(vl_fuzz_libs_brain_spikes_csv vorloop::brain_offline)
set(vl_fuzz_libs_tf_ports vorloop::tf_host)
set(vl_fuzz_libs_mcap_reader vorloop::mcap)

# The plugin whose port table is the fuzz input (C, so that the fuzz build's C++ sanitizer flags
# do not reach a module linked with --no-undefined).
vorloop_add_tf_plugin(vl_tf_fuzz_port_table SOURCES port_table_plugin.c)

set(vl_fuzz_all)
foreach(t ${vl_fuzz_targets})
  if(VL_FUZZ)
    set(exe fuzz_${t})
    add_executable(${exe} fuzz_${t}.cpp ${vl_fuzz_srcs_${t}})
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
  else()
    set(exe fuzz_replay_${t})
    add_executable(${exe} fuzz_${t}.cpp replay_main.cpp ${vl_fuzz_srcs_${t}})
    add_test(NAME fuzz_replay_${t} COMMAND ${exe} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t})
    set_tests_properties(fuzz_replay_${t} PROPERTIES LABELS "unit;fast;fuzz" TIMEOUT 120)
  endif()
  target_link_libraries(${exe} PRIVATE ${vl_fuzz_libs_${t}} vorloop::build_flags)
  target_include_directories(${exe} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${exe} PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  list(APPEND vl_fuzz_all ${exe})
endforeach()
foreach(exe fuzz_tf_ports fuzz_replay_tf_ports)
  if(TARGET ${exe})
    add_dependencies(${exe} vl_tf_fuzz_port_table)
    target_compile_definitions(${exe} PRIVATE
      VL_FUZZ_PLUGIN="$<TARGET_FILE:vl_tf_fuzz_port_table>")
  endif()
endforeach()
if(VL_FUZZ)
  add_custom_target(fuzz_all DEPENDS ${vl_fuzz_all})
endif()
