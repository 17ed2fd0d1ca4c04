# cmake -DEXE=<program> "-DARGS=<arguments>" "-DEXPECT=<regex>" -P run_smoke.cmake
#
# A smoke test of a benchmark: passes if the program exits with code 0 and its standard output
# matches EXPECT (it ran and reported); fails if it exits otherwise, crashes (a signal is not
# exit code 0) or reports nothing. Its output is passed through for the test log.
separate_arguments(args UNIX_COMMAND "${ARGS}")
execute_process(COMMAND ${EXE} ${args} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message("${out}${err}")
if(NOT rc STREQUAL "0")
  message(FATAL_ERROR "${EXE} ${ARGS}: exited with '${rc}' (expected 0)")
endif()
if(NOT out MATCHES "${EXPECT}")
  message(FATAL_ERROR "${EXE} ${ARGS}: exited with 0 but its output does not match '${EXPECT}'")
endif()
