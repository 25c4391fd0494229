# In-betweening: masks, the SLERP / inertialization baselines and honour_constraints
# (include/nemf/inbetween.hpp), and `nemf inbetween` end to end. Included from tests/CMakeLists.txt.
nemf_test(test_inbetween)
add_test(NAME inbetween COMMAND test_inbetween)

if(TARGET nemf_cli AND TARGET nemf_motion)
  if(NOT DEFINED NEMF_SHARED_DIR)
    set(NEMF_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared")
  endif()
  add_test(NAME inbetween_cli
           COMMAND ${CMAKE_COMMAND} -DNEMF=$<TARGET_FILE:nemf_cli> -DPYTHON=${NEMF_PYTHON} -DSOURCE=${PROJECT_SOURCE_DIR}
                   -DSHARED=${NEMF_SHARED_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/inbetween_cli_work
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/tools/inbetween_cli_test.cmake)
  set_tests_properties(inbetween_cli PROPERTIES TIMEOUT 600)
endif()
