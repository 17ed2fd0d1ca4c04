# Helper: one GoogleTest executable per room, its tests discovered by ctest.
# Tests get a bounded run time (TIMEOUT); benchmarks are not tests and carry the label "bench".
function(vl_add_gtest name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main vorloop::build_flags)
  # gtest_discover_tests flattens a ";" list in PROPERTIES, so the labels are set by an include
  # file that runs after discovery.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_LIST ${name}_TESTS
                       PROPERTIES TIMEOUT ${ARG_TIMEOUT})
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake
       "set_tests_properties(\${${name}_TESTS} PROPERTIES LABELS \"${ARG_LABELS}\")\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES
               ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake)
  # The sanitizer build of CI builds only what its tests run (.ci/run: labels fast and dds).
  if(ARG_LABELS MATCHES "(^|;)(fast|dds)(;|$)")
    set_property(GLOBAL APPEND PROPERTY VL_UNIT_AND_DDS_TEST_TARGETS ${name})
  endif()
endfunction()

if(VL_BUILD_TESTS)
  add_subdirectory(common)
endif()
foreach(room transfer_functions brain body orchestrator transport tools e2e faults fuzz)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${room}/CMakeLists.txt)
    add_subdirectory(${room})
  endif()
endforeach()

# `cmake --build B --target vl_unit_and_dds_tests`: the executables of the tests labelled fast or
# dds (their plugins and peer processes are their dependencies) and the DDS leftover check, not
# the e2e tests, tools or benchmarks. The fuzz replays (label fuzz) are not in it: CI runs their
# corpora through the libFuzzer build, under ASan + UBSan too (scripts/fuzz.sh).
if(VL_BUILD_TESTS)
  get_property(vl_unit_and_dds GLOBAL PROPERTY VL_UNIT_AND_DDS_TEST_TARGETS)
  add_custom_target(vl_unit_and_dds_tests)
  add_dependencies(vl_unit_and_dds_tests ${vl_unit_and_dds} vl_shm_check)
endif()
