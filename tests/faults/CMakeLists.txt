# Fault tests (issue 11): the real binaries under faults the tests create themselves.
add_test(NAME faults_full_disk
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/full_disk.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
                 ${PROJECT_SOURCE_DIR})
set_tests_properties(faults_full_disk PROPERTIES LABELS "e2e;faults" TIMEOUT 180 RESOURCE_LOCK e2e
                     DEPENDS dds_shm_leftovers)
foreach(t progress run_dirs)
  add_test(NAME faults_${t}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/${t}.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
                   ${PROJECT_SOURCE_DIR})
  set_tests_properties(faults_${t} PROPERTIES LABELS "e2e;faults" TIMEOUT 240 RESOURCE_LOCK e2e
                       DEPENDS dds_shm_leftovers)
endforeach()

# The leftover check of the DDS tests (fixture vl_shm_leftovers, which every lockstep, state and
# netns test requires: tests/transport/CMakeLists.txt): a snapshot of the dead Fast DDS files in
# /dev/shm before the first of them, the check after the last (ctest runs fixture setups first
# and cleanups last); any file left by a test that killed a process and did not clean up after it
# fails the check (shm_check.cpp). The e2e tests run after the check (DEPENDS), so that what they
# leave is not blamed on the DDS tests (docs/faults.md: measured alone, none leaves files now).
add_executable(vl_shm_check shm_check.cpp)
target_link_libraries(vl_shm_check PRIVATE vorloop::transport vorloop::build_flags)
set(vl_shm_snapshot ${CMAKE_CURRENT_BINARY_DIR}/shm_before_dds_tests.txt)
add_test(NAME dds_shm_snapshot COMMAND vl_shm_check snapshot ${vl_shm_snapshot})
add_test(NAME dds_shm_leftovers COMMAND vl_shm_check check ${vl_shm_snapshot})
set_tests_properties(dds_shm_snapshot PROPERTIES FIXTURES_SETUP vl_shm_leftovers
                     LABELS "slow;dds" TIMEOUT 30 RUN_SERIAL TRUE)
set_tests_properties(dds_shm_leftovers PROPERTIES FIXTURES_CLEANUP vl_shm_leftovers
                     LABELS "slow;dds" TIMEOUT 30 RUN_SERIAL TRUE)
# After `fastdds shm clean` (when it is there): what that removes is not "there before".
set_tests_properties(dds_shm_snapshot PROPERTIES DEPENDS transport_shm_clean)
# The check itself fails on a new dead file (and only on that).
add_test(NAME dds_shm_check_selftest
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/shm_check_selftest.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
set_tests_properties(dds_shm_check_selftest PROPERTIES LABELS "unit;fast" TIMEOUT 30)
