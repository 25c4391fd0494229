# The helper of the CLI test scripts (include()d by them): run(expect_success COMMAND...) runs a command,
# prints it with its output, fails the test when the exit status is not as expected or when a failing
# command printed nothing on stderr, and leaves its stdout / stderr in last_out / last_err.
function(run expect_success)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message(STATUS "$ ${ARGN}\n${out}${err}")
  if(expect_success AND NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (exit ${rc})")
  elseif(NOT expect_success AND rc EQUAL 0)
    message(FATAL_ERROR "should have failed")
  endif()
  if(NOT expect_success AND err STREQUAL "")
    message(FATAL_ERROR "failed without a message")
  endif()
  set(last_out "${out}" PARENT_SCOPE)
  set(last_err "${err}" PARENT_SCOPE)
endfunction()
