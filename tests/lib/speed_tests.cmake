# Kernels and batched decode. Included from tests/CMakeLists.txt.
#
# test_kernels runs with the kernels this build selects (SIMD when NEMF_NATIVE is on, the default for
# the top-level build); the *_scalar targets are the same sources compiled with NEMF_FORCE_SCALAR, so
# the portable path, golden comparisons included, is tested on every build.
nemf_test(test_kernels)
add_test(NAME kernels COMMAND test_kernels "--test-case-exclude=golden paper*")
add_test(NAME kernels_golden_paper COMMAND test_kernels "--test-case=golden paper*")

function(nemf_scalar_test name source)
  nemf_test_target(${name} ${source} DEFINITIONS NEMF_FORCE_SCALAR)
endfunction()

# On x86-64 with NEMF_NATIVE, *_avx2 targets: the same sources built without AVX-512, so that an
# AVX-512 machine also runs the AVX2 kernels (GCC and Clang apply -mno-avx512f whatever its position
# relative to -march=native). On a machine without AVX-512 they repeat the main test.
function(nemf_avx2_test name source)
  nemf_test_target(${name} ${source} OPTIONS -mno-avx512f)
endfunction()
if(NEMF_NATIVE AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set(NEMF_AVX2_TESTS ON)
else()
  set(NEMF_AVX2_TESTS OFF)
endif()

find_package(Threads REQUIRED)
if(NEMF_AVX2_TESTS)
  nemf_avx2_test(test_kernels_avx2 test_kernels.cpp)
  target_link_libraries(test_kernels_avx2 PRIVATE Threads::Threads)
  add_test(NAME kernels_avx2 COMMAND test_kernels_avx2 "--test-case-exclude=golden paper*")
  # AVX-512 without VNNI: the integer products through pmaddwd (int8 x int16, u8 x int8) instead of
  # vpdpwssd / vpdpbusd.
  nemf_test_target(test_kernels_no_vnni test_kernels.cpp OPTIONS -mno-avx512vnni)
  target_link_libraries(test_kernels_no_vnni PRIVATE Threads::Threads)
  add_test(NAME kernels_no_vnni COMMAND test_kernels_no_vnni "--test-case-exclude=golden paper*")
endif()
# aarch64: the kernels also built for Armv8.6 with I8MM (NEON usdot for the 8-bit activation products),
# where the compiler knows the flag (qemu-user's default CPU runs it).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "aarch64|arm64")
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=armv8.6-a+i8mm NEMF_HAVE_I8MM_FLAG)
  if(NEMF_HAVE_I8MM_FLAG)
    nemf_test_target(test_kernels_i8mm test_kernels.cpp OPTIONS -march=armv8.6-a+i8mm)
    target_link_libraries(test_kernels_i8mm PRIVATE Threads::Threads)
    add_test(NAME kernels_i8mm COMMAND test_kernels_i8mm "--test-case-exclude=golden paper*")
  endif()
endif()
nemf_scalar_test(test_kernels_scalar test_kernels.cpp)
target_link_libraries(test_kernels PRIVATE Threads::Threads)
target_link_libraries(test_kernels_scalar PRIVATE Threads::Threads)
add_test(NAME kernels_scalar COMMAND test_kernels_scalar "--test-case-exclude=golden paper*")
add_test(NAME kernels_golden_paper_scalar COMMAND test_kernels_scalar "--test-case=golden paper*")
set_tests_properties(kernels_golden_paper kernels_golden_paper_scalar PROPERTIES TIMEOUT 900)
# The batch-against-single comparison also reads the precision set where a build has made it
# (tests/lib/precision_tests.cmake, NEMF_PRECISION_DIR); the files it lacks are skipped.
set(_nemf_kernels_precision_dir "${NEMF_PRECISION_DIR}")
if(NOT _nemf_kernels_precision_dir)
  set(_nemf_kernels_precision_dir "${CMAKE_CURRENT_BINARY_DIR}/precision")
endif()
foreach(_t test_kernels test_kernels_scalar test_kernels_avx2 test_kernels_no_vnni test_kernels_i8mm)
  if(TARGET ${_t})
    target_compile_definitions(${_t} PRIVATE NEMF_PRECISION_DIR="${_nemf_kernels_precision_dir}")
  endif()
endforeach()
if(NEMF_GENERATE_GOLDEN)
  set_tests_properties(kernels_golden_paper kernels_golden_paper_scalar PROPERTIES FIXTURES_REQUIRED golden_paper)
endif()

nemf_scalar_test(test_layers_scalar test_layers.cpp)
add_test(NAME layers_scalar COMMAND test_layers_scalar)

nemf_scalar_test(test_field_scalar test_field.cpp)
target_link_libraries(test_field_scalar PRIVATE Threads::Threads)
add_test(NAME field_scalar COMMAND test_field_scalar "--test-case-exclude=golden paper*,golden single*")
add_test(NAME field_golden_paper_scalar COMMAND test_field_scalar "--test-case=golden paper*")
set_tests_properties(field_golden_paper_scalar PROPERTIES TIMEOUT 900)
if(NEMF_GENERATE_GOLDEN)
  set_tests_properties(field_golden_paper_scalar PROPERTIES FIXTURES_REQUIRED golden_paper)
endif()

# The benchmark harness, seconds long, as a smoke test (it asserts no time; peers that are missing are
# reported as skipped). Needs the benchmark targets of this build tree.
option(NEMF_BENCH_SMOKE_TEST "Run benchmarks/run --smoke as a test" ON)
if(TARGET nemf_bench AND NEMF_BENCH_SMOKE_TEST AND NOT NEMF_SANITIZE)
  add_test(NAME bench_smoke COMMAND ${PROJECT_SOURCE_DIR}/benchmarks/run --smoke --build-dir ${PROJECT_BINARY_DIR}
                                    --json ${CMAKE_CURRENT_BINARY_DIR}/bench_smoke.json)
  set_tests_properties(bench_smoke PROPERTIES TIMEOUT 300)
endif()
