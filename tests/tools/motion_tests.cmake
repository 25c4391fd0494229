# Motion I/O and preparation tests (tools/motion/): BVH reader/writer, preparation pipeline, the
# C++ <-> Python feature cross-check and the BVH fuzzer. Included from tests/CMakeLists.txt.
set(NEMF_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH
    "The shared folder holding data/mocap (CMU BVH clips); tests that need it skip when it is absent")
set(NEMF_MOTION_CROSSCHECK_CLIP "cmu_mb/02_01.bvh" CACHE STRING "Clip (under data/mocap) of the C++/Python feature cross-check")

if(TARGET nemf_motion)
  foreach(t test_bvh test_motion_prep)
    nemf_test(${t})
    target_link_libraries(${t} PRIVATE nemf_motion)
    target_compile_definitions(${t} PRIVATE NEMF_SHARED_DIR="${NEMF_SHARED_DIR}")
  endforeach()
  add_test(NAME bvh COMMAND test_bvh)
  add_test(NAME motion_prep COMMAND test_motion_prep)
  set_tests_properties(bvh motion_prep PROPERTIES TIMEOUT 600)

  # Clips of any length through the shipped model (tools/motion/reconstruct.hpp); skips without the clips.
  nemf_test(test_reconstruct)
  target_link_libraries(test_reconstruct PRIVATE nemf_motion)
  target_compile_definitions(test_reconstruct PRIVATE NEMF_SHARED_DIR="${NEMF_SHARED_DIR}")
  add_test(NAME reconstruct COMMAND test_reconstruct)
  set_tests_properties(reconstruct PROPERTIES TIMEOUT 900)

  # The library's motion front end (include/nemf/motion.hpp) against the tools' double features; skips without the clip.
  nemf_test(test_motion_front)
  target_link_libraries(test_motion_front PRIVATE nemf_motion)
  target_compile_definitions(test_motion_front PRIVATE NEMF_SHARED_DIR="${NEMF_SHARED_DIR}")
  add_test(NAME motion_front_tools COMMAND test_motion_front)

  # Cross-check: C++ writes the features of one clip, the Python twin computes and compares them.
  add_executable(motion_features_dump tools/motion_features_dump.cpp)
  target_link_libraries(motion_features_dump PRIVATE nemf_motion nemf_dev_flags)
  if(NEMF_NO_EXCEPTIONS)
    target_compile_options(motion_features_dump PRIVATE -fno-exceptions -fno-rtti)
  endif()
  set(NEMF_MOTION_CLIP "${NEMF_SHARED_DIR}/data/mocap/${NEMF_MOTION_CROSSCHECK_CLIP}")
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/motion_work)
  # 30 fps (the model's rate: every 4th source frame), 45 fps (slerp between source frames), and the
  # left-right mirror image at 30 fps (mirror_prepared against nemf_motion.prepare_cmu(mirror=True)).
  # And a Bandai Namco clip with its skeleton map (joint_Root folded, centimetres, no T-pose frame).
  foreach(variant 30 45 30_mirror 30_bandai)
    string(REGEX REPLACE "_.*" "" fps ${variant})
    set(mirror_arg "")
    set(mirror_env 0)
    set(map_env "")
    set(clip_file ${NEMF_MOTION_CLIP})
    if(variant MATCHES "_mirror")
      set(mirror_arg mirror)
      set(mirror_env 1)
    elseif(variant MATCHES "_bandai")
      set(mirror_arg map=${PROJECT_SOURCE_DIR}/models/maps/bandai_namco.json)
      set(map_env ${PROJECT_SOURCE_DIR}/models/maps/bandai_namco.json)
      set(clip_file ${NEMF_SHARED_DIR}/data/mocap/bandai/dataset-1/dataset-1_walk_normal_001.bvh)
    endif()
    set(features "${CMAKE_CURRENT_BINARY_DIR}/motion_work/features_cpp_${variant}fps.txt")
    add_test(NAME motion_features_cpp_${variant}fps COMMAND motion_features_dump ${clip_file} ${features} ${fps} ${mirror_arg})
    set_tests_properties(motion_features_cpp_${variant}fps PROPERTIES FIXTURES_SETUP motion_features_${variant} SKIP_RETURN_CODE 77)
    if(NEMF_PYTHON_TESTS AND EXISTS ${clip_file})  # absent: motion_features_cpp_* report the skip
      add_test(NAME motion_features_crosscheck_${variant}fps
               COMMAND ${CMAKE_COMMAND} -E env NEMF_CPP_FEATURES=${features} NEMF_CPP_FEATURES_CLIP=${clip_file}
                       NEMF_CPP_FEATURES_FPS=${fps} NEMF_CPP_FEATURES_MIRROR=${mirror_env} NEMF_CPP_FEATURES_MAP=${map_env}
                       PYTHONPATH=${NEMF_PYTHON_PATH} ${NEMF_PYTHON} -m unittest -v test_motion.CrossCheck
               WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tools/python)
      set_tests_properties(motion_features_crosscheck_${variant}fps PROPERTIES FIXTURES_REQUIRED motion_features_${variant} TIMEOUT 300)
    endif()
  endforeach()
endif()

if(NEMF_BUILD_FUZZERS AND TARGET nemf_motion)
  add_executable(fuzz_bvh tools/fuzz_bvh.cpp)
  target_link_libraries(fuzz_bvh PRIVATE nemf_motion)
  target_compile_options(fuzz_bvh PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g -O1)
  target_link_options(fuzz_bvh PRIVATE -fsanitize=fuzzer,address,undefined)
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/fuzz_work_bvh)
  add_test(NAME fuzz_bvh
           COMMAND ${CMAKE_COMMAND} -E env ASAN_OPTIONS=detect_leaks=1
                   $<TARGET_FILE:fuzz_bvh> -max_total_time=${NEMF_FUZZ_SECONDS} -seed=1 -max_len=4096
                   -dict=${CMAKE_CURRENT_SOURCE_DIR}/tools/fuzz_bvh.dict
                   -print_final_stats=1 ${CMAKE_CURRENT_BINARY_DIR}/fuzz_work_bvh ${CMAKE_CURRENT_SOURCE_DIR}/tools/fuzz_corpus_bvh)
  set_tests_properties(fuzz_bvh PROPERTIES TIMEOUT 300)
  # Skeleton maps (JSON): needs nlohmann/json.
  find_package(nlohmann_json 3 CONFIG QUIET)
  if(nlohmann_json_FOUND)
    add_executable(fuzz_skeleton_map tools/fuzz_skeleton_map.cpp)
    target_link_libraries(fuzz_skeleton_map PRIVATE nemf_motion nlohmann_json::nlohmann_json)
    target_compile_definitions(fuzz_skeleton_map PRIVATE JSON_NOEXCEPTION)
    target_compile_options(fuzz_skeleton_map PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g -O1)
    target_link_options(fuzz_skeleton_map PRIVATE -fsanitize=fuzzer,address,undefined)
    file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/fuzz_work_skeleton_map)
    add_test(NAME fuzz_skeleton_map
             COMMAND ${CMAKE_COMMAND} -E env ASAN_OPTIONS=detect_leaks=1
                     $<TARGET_FILE:fuzz_skeleton_map> -max_total_time=${NEMF_FUZZ_SECONDS} -seed=1 -max_len=4096
                     -print_final_stats=1 ${CMAKE_CURRENT_BINARY_DIR}/fuzz_work_skeleton_map ${PROJECT_SOURCE_DIR}/models/maps)
    set_tests_properties(fuzz_skeleton_map PROPERTIES TIMEOUT 300)
  endif()
endif()

# `nemf renavigate` end to end (tests/tools/renavigate_cli_test.cmake).
if(TARGET nemf_cli AND TARGET nemf_motion)
  if(NOT DEFINED NEMF_SHARED_DIR)
    set(NEMF_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared")
  endif()
  add_test(NAME renavigate_cli
           COMMAND ${CMAKE_COMMAND} -DNEMF=$<TARGET_FILE:nemf_cli> -DPYTHON=${NEMF_PYTHON} -DSOURCE=${PROJECT_SOURCE_DIR}
                   -DSHARED=${NEMF_SHARED_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/renavigate_cli_work
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/tools/renavigate_cli_test.cmake)
  set_tests_properties(renavigate_cli PROPERTIES TIMEOUT 600)
endif()

# Single-motion fitting and its BVH decode (tests/tools/fit_cli_test.cmake).
if(TARGET nemf_cli AND NEMF_PYTHON_TESTS)
  if(NOT DEFINED NEMF_SHARED_DIR)
    set(NEMF_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared")
  endif()
  add_test(NAME fit_cli
           COMMAND ${CMAKE_COMMAND} -DNEMF=$<TARGET_FILE:nemf_cli> -DPYTHON=${NEMF_PYTHON} -DSOURCE=${PROJECT_SOURCE_DIR}
                   -DSHARED=${NEMF_SHARED_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/fit_cli_work
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/tools/fit_cli_test.cmake)
  set_tests_properties(fit_cli PROPERTIES TIMEOUT 600)
endif()

# Skeleton maps, --first-frame, nemf encode / decode --z (tests/tools/skeleton_cli_test.cmake).
if(TARGET nemf_cli AND NEMF_PYTHON_TESTS)
  if(NOT DEFINED NEMF_SHARED_DIR)
    set(NEMF_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared")
  endif()
  add_test(NAME skeleton_cli
           COMMAND ${CMAKE_COMMAND} -DNEMF=$<TARGET_FILE:nemf_cli> -DPYTHON=${NEMF_PYTHON} -DSOURCE=${PROJECT_SOURCE_DIR}
                   -DSHARED=${NEMF_SHARED_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/skeleton_cli_work
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/tools/skeleton_cli_test.cmake)
  set_tests_properties(skeleton_cli PROPERTIES TIMEOUT 600)
endif()
