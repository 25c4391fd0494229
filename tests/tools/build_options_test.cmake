# Every combination of NEMF_BUILD_TESTS / NEMF_BUILD_TOOLS / NEMF_BUILD_BENCHMARKS configures, the
# corners that the test stages do not build are built here, and a machine without CLI11 or nlohmann/json
# still configures and builds the library part (the tool is skipped with a warning).
# Run with: cmake -DSOURCE=<repo> -DWORK=<dir> -DGENERATOR=<generator> -P build_options_test.cmake
function(configure_and_build dir build)
  file(REMOVE_RECURSE ${dir})
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE} -B ${dir} -G ${GENERATOR} -DCMAKE_BUILD_TYPE=Release
                          -DNEMF_GENERATE_GOLDEN=OFF -DNEMF_PYTHON_TESTS=OFF -DNEMF_CONSUMER_TESTS=OFF ${ARGN}
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "configure ${ARGN} failed (${rc}):\n${out}\n${err}")
  endif()
  set(last_configure_output "${out}${err}" PARENT_SCOPE)
  if(build)
    execute_process(COMMAND ${CMAKE_COMMAND} --build ${dir} -j 2 RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
    if(NOT rc EQUAL 0)
      message(FATAL_ERROR "build ${ARGN} failed (${rc}):\n${out}\n${err}")
    endif()
  endif()
  message(STATUS "ok (build ${build}): ${ARGN}")
endfunction()

# The release, -fno-exceptions and sanitizer stages of tools/run_tests.sh build (ON ON ON), (ON OFF OFF)
# and (ON ON OFF). Built here: the tools alone, the benchmarks alone and nothing (OFF OFF OFF); the other
# corners only configure (their targets are the union of corners that are built).
foreach(tests ON OFF)
  foreach(tools ON OFF)
    foreach(benchmarks ON OFF)
      set(build FALSE)
      if(tests STREQUAL "OFF" AND NOT (tools STREQUAL "ON" AND benchmarks STREQUAL "ON"))
        set(build TRUE)
      endif()
      configure_and_build(${WORK}/t${tests}_x${tools}_b${benchmarks} ${build} -DNEMF_BUILD_TESTS=${tests}
                          -DNEMF_BUILD_TOOLS=${tools} -DNEMF_BUILD_BENCHMARKS=${benchmarks})
    endforeach()
  endforeach()
endforeach()

# Without CLI11 and nlohmann/json: configures with a warning, skips the tool, builds the rest.
configure_and_build(${WORK}/no_cli_deps TRUE -DNEMF_BUILD_TESTS=OFF -DNEMF_BUILD_BENCHMARKS=OFF
                    -DCMAKE_DISABLE_FIND_PACKAGE_CLI11=ON -DCMAKE_DISABLE_FIND_PACKAGE_nlohmann_json=ON)
if(NOT last_configure_output MATCHES "The nemf tool needs CLI11 and nlohmann/json")
  message(FATAL_ERROR "no warning that the tool is skipped:\n${last_configure_output}")
endif()
if(EXISTS ${WORK}/no_cli_deps/tools/nemf)
  message(FATAL_ERROR "the tool was built without its dependencies")
endif()
