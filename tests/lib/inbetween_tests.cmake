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

# nemf::direct_latents (the in-betweening encoders LENM / GENM, weights_format.md §13) against PyTorch:
# a model with LENM / GENM trained for a few steps from models/default.nemf on three CMU clips (nemf_tools.direct
# --smoke, learning rate 0.01 so that the mask weights move), and two goldens (05_01 frames 10..137, gap 30
# and keyframes every 20) of nemf_tools.direct --golden.
nemf_test(test_direct)
if(NEMF_PYTHON_TESTS)
  if(NOT DEFINED NEMF_SHARED_DIR)
    set(NEMF_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared")
  endif()
  set(NEMF_DIRECT_WORK ${CMAKE_CURRENT_BINARY_DIR}/direct_work)
  set(_cmu ${NEMF_SHARED_DIR}/data/mocap/cmu_mb)
  add_test(NAME direct_generate_model
           COMMAND ${NEMF_PYTHON_TOOLS} -m nemf_tools.direct --blob ${PROJECT_SOURCE_DIR}/models/default.nemf
                   --out ${NEMF_DIRECT_WORK} --data ${_cmu} --smoke --iterations 4 --val-every 4 --lr 0.01
                   --lr-final 1 --threads 1)
  add_test(NAME direct_generate_golden
           COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${NEMF_PYTHON_PATH} sh -c
                   "${NEMF_PYTHON} -m nemf_tools.direct --blob ${NEMF_DIRECT_WORK}/model.nemf --data ${_cmu} --threads 1 --clip 05_01 --first-frame 10 --gap 30 --golden ${NEMF_DIRECT_WORK}/golden_gap.bin && ${NEMF_PYTHON} -m nemf_tools.direct --blob ${NEMF_DIRECT_WORK}/model.nemf --data ${_cmu} --threads 1 --clip 05_01 --first-frame 10 --every 20 --golden ${NEMF_DIRECT_WORK}/golden_every.bin")
  add_test(NAME inbetween_direct COMMAND test_direct)
  set_tests_properties(direct_generate_model PROPERTIES FIXTURES_SETUP direct_model TIMEOUT 600)
  set_tests_properties(direct_generate_golden PROPERTIES FIXTURES_REQUIRED direct_model FIXTURES_SETUP direct_golden
                       TIMEOUT 300)
  set_tests_properties(inbetween_direct PROPERTIES FIXTURES_REQUIRED "direct_model;direct_golden"
                       ENVIRONMENT NEMF_DIRECT_WORK=${NEMF_DIRECT_WORK})
  if(TARGET nemf_cli AND TARGET nemf_motion)
    add_test(NAME direct_cli
             COMMAND ${CMAKE_COMMAND} -DNEMF=$<TARGET_FILE:nemf_cli> -DPYTHON=${NEMF_PYTHON} -DSOURCE=${PROJECT_SOURCE_DIR}
                     -DSHARED=${NEMF_SHARED_DIR} -DDIRECT=${NEMF_DIRECT_WORK}/model.nemf
                     -DWORK=${CMAKE_CURRENT_BINARY_DIR}/direct_cli_work -P ${CMAKE_CURRENT_SOURCE_DIR}/tools/direct_cli_test.cmake)
    set_tests_properties(direct_cli PROPERTIES FIXTURES_REQUIRED direct_model TIMEOUT 600)
    # the shipped models/default_direct.nemf: default.nemf plus LENM / GENM, --method direct with its defaults
    add_test(NAME direct_model
             COMMAND ${CMAKE_COMMAND} -DNEMF=$<TARGET_FILE:nemf_cli> -DPYTHON=${NEMF_PYTHON} -DSOURCE=${PROJECT_SOURCE_DIR}
                     -DSHARED=${NEMF_SHARED_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/direct_model_work
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/tools/direct_model_test.cmake)
    set_tests_properties(direct_model PROPERTIES ENVIRONMENT PYTHONPATH=${NEMF_PYTHON_PATH} TIMEOUT 300)
    # the same for models/bandai_direct.nemf (bandai.nemf plus LENM / GENM; its map has no mirror plane)
    add_test(NAME direct_model_bandai
             COMMAND ${CMAKE_COMMAND} -DNEMF=$<TARGET_FILE:nemf_cli> -DPYTHON=${NEMF_PYTHON} -DSOURCE=${PROJECT_SOURCE_DIR}
                     -DSHARED=${NEMF_SHARED_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/direct_model_bandai_work
                     -DPLAIN=${PROJECT_SOURCE_DIR}/models/bandai.nemf -DDIRECT=${PROJECT_SOURCE_DIR}/models/bandai_direct.nemf
                     -DCLIP=${NEMF_SHARED_DIR}/data/mocap/bandai/dataset-1/dataset-1_walk_proud_001.bvh -DMIRROR=False
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/tools/direct_model_test.cmake)
    set_tests_properties(direct_model_bandai PROPERTIES ENVIRONMENT PYTHONPATH=${NEMF_PYTHON_PATH} TIMEOUT 300)
  endif()
  if(TARGET test_alloc)
    add_test(NAME no_allocation_in_direct COMMAND test_alloc "--test-case=direct*")
    set_tests_properties(no_allocation_in_direct PROPERTIES FIXTURES_REQUIRED direct_model
                         ENVIRONMENT NEMF_DIRECT_WORK=${NEMF_DIRECT_WORK})
  endif()
endif()
