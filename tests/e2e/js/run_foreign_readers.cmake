# ctest e2e_foreign_readers: a 3-trial recording read by independent MCAP/CDR readers (npm packages
# @mcap/core and @foxglove/omgidl-serialization, with Debian's nodejs and npm).
#   cmake -DORCHESTRATOR=<exe> -DCONFIG=<rvor.yaml> -DJS_SRC=<tests/e2e/js> -DWORK=<dir> -P this
find_program(NODE node)
find_program(NPM npm)
if(NOT NODE OR NOT NPM)
  message(FATAL_ERROR "nodejs and npm are needed (Debian packages nodejs npm; scripts/bootstrap.sh)")
endif()
file(MAKE_DIRECTORY ${WORK})
configure_file(${JS_SRC}/package.json ${WORK}/package.json COPYONLY)
configure_file(${JS_SRC}/read_recording.mjs ${WORK}/read_recording.mjs COPYONLY)
set(stamp ${WORK}/node_modules/.vorloop-installed)
if(NOT EXISTS ${stamp} OR ${JS_SRC}/package.json IS_NEWER_THAN ${stamp})
  execute_process(COMMAND ${NPM} install --no-audit --no-fund --loglevel=error
                  WORKING_DIRECTORY ${WORK} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out
                  TIMEOUT 240)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "npm install in ${WORK} failed (${rc}): is the npm registry reachable? "
                        "This test needs @mcap/core and @foxglove/omgidl-serialization from it "
                        "once (then they are cached in ${WORK}/node_modules).\n${out}")
  endif()
  file(TOUCH ${stamp})
endif()
file(REMOVE_RECURSE ${WORK}/run)
execute_process(COMMAND ${ORCHESTRATOR} run ${CONFIG} --trials 3 --in-process --no-figures --quiet
                        --out ${WORK}/run
                RESULT_VARIABLE rc ERROR_VARIABLE err TIMEOUT 240)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "orchestrator run failed (${rc}):\n${err}")
endif()
execute_process(COMMAND ${NODE} ${WORK}/read_recording.mjs ${WORK}/run/recording.mcap
                        ${WORK}/run/cycles.csv 3 100
                WORKING_DIRECTORY ${WORK} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out
                TIMEOUT 120)
message("${out}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the foreign readers refused or misread ${WORK}/run/recording.mcap")
endif()
