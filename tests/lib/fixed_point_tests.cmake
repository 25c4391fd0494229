# The integer-only decoder (weights_format.md §10). Included from tests/CMakeLists.txt.
#
# fixed_point: the committed fixtures (tests/fixtures/small_v2_int{8,16}_fxpt.*) against the reference
# evaluator of nemf_tools.fixed, FXPT validation, API errors. fixed_point_generated: the shipped model,
# quantized to int8 and int16 and given an FXPT section during the run (files in NEMF_GOLDEN_DIR, which the
# noexcept, sanitizer and aarch64 stages of tools/run_tests.sh read from the release build).
# fixed_point_scalar / fixed_point_avx2: the same tests with the plain-loop and the AVX2 integer products
# (speed_tests.cmake's helpers), against the same reference bits.
nemf_test(test_fixed_point)
add_test(NAME fixed_point COMMAND test_fixed_point "--test-case-exclude=*generated*,*paper*")
add_test(NAME fixed_point_generated COMMAND test_fixed_point "--test-case=*generated*")
nemf_scalar_test(test_fixed_point_scalar test_fixed_point.cpp)
add_test(NAME fixed_point_scalar COMMAND test_fixed_point_scalar "--test-case-exclude=*generated*,*paper*")
if(NEMF_AVX2_TESTS)
  nemf_avx2_test(test_fixed_point_avx2 test_fixed_point.cpp)
  add_test(NAME fixed_point_avx2 COMMAND test_fixed_point_avx2 "--test-case-exclude=*generated*,*paper*")
endif()
set_tests_properties(fixed_point_generated PROPERTIES TIMEOUT 600)
if(NEMF_GENERATE_GOLDEN)
  file(MAKE_DIRECTORY ${NEMF_GOLDEN_DIR})
  foreach(p int8 int16)
    add_test(NAME fixed_point_quantize_${p}
             COMMAND ${NEMF_PYTHON_TOOLS} -m nemf_tools.quantize ${PROJECT_SOURCE_DIR}/models/default.nemf
                     -o ${NEMF_GOLDEN_DIR}/default_${p}.nemf --precision ${p})
    add_test(NAME fixed_point_generate_${p}
             COMMAND ${NEMF_PYTHON_TOOLS} -m nemf_tools.fixed ${NEMF_GOLDEN_DIR}/default_${p}.nemf
                     -o ${NEMF_GOLDEN_DIR}/fixed_default_${p}.nemf --golden ${NEMF_GOLDEN_DIR}/fixed_default_${p}.fxgolden
                     --cases 3 --frames 64)
    set_tests_properties(fixed_point_quantize_${p} PROPERTIES FIXTURES_SETUP fixed_quantized_${p} TIMEOUT 300)
    set_tests_properties(fixed_point_generate_${p} PROPERTIES FIXTURES_REQUIRED fixed_quantized_${p}
                         FIXTURES_SETUP fixed_default TIMEOUT 300)
  endforeach()
  set_tests_properties(fixed_point_generated PROPERTIES FIXTURES_REQUIRED fixed_default)
  # fixed_point_paper: the paper-size model's int8 blob of the precision tests with an FXPT section,
  # integer-only against f32 (reported; the goal is not gating, as for the float int8 path).
  add_test(NAME fixed_point_generate_paper
           COMMAND ${NEMF_PYTHON_TOOLS} -m nemf_tools.fixed ${NEMF_PRECISION_DIR}/paper_dense.int8.nemf
                   -o ${NEMF_GOLDEN_DIR}/fixed_paper_int8.nemf)
  set_tests_properties(fixed_point_generate_paper PROPERTIES FIXTURES_REQUIRED precision_paper FIXTURES_SETUP fixed_paper
                       TIMEOUT 600)
  add_test(NAME fixed_point_paper COMMAND test_fixed_point "--test-case=*paper*")
  set_tests_properties(fixed_point_paper PROPERTIES FIXTURES_REQUIRED fixed_paper TIMEOUT 600)
  target_compile_definitions(test_fixed_point PRIVATE NEMF_PRECISION_DIR="${NEMF_PRECISION_DIR}")
endif()
