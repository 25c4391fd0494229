# Run-time dispatch (x86-64, GCC or Clang; include/nemf/detail/kernels/dispatch.hpp). Included from
# tests/CMakeLists.txt.
#
# dispatch_dump (tests/lib/dispatch_dump.cpp) writes the bits of every kernel call and of whole decodes of
# the shipped model and the golden models. It is built with baseline x86-64 flags (run-time dispatch) and
# once per compile-time backend: scalar (baseline, NEMF_NO_DISPATCH), avx2 (-mavx2 -mfma -mf16c), avx512
# (F + BW + VL + DQ), avx512_vnni (the same + VNNI) and -march=native. Test dispatch_<backend>: the
# baseline program forced to that backend writes the same bytes as that backend's build (skipped where the
# CPU lacks it); dispatch_native: the baseline program left to choose writes the bytes of the
# -march=native build. test_kernels_dispatch: the kernel tests built with baseline flags, on the backend
# the CPU gets.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # nemf_dev_flags without its -march=native (which would come after a target's own -march), then
  # baseline x86-64.
  get_target_property(_nemf_opts nemf_dev_flags INTERFACE_COMPILE_OPTIONS)
  get_target_property(_nemf_link nemf_dev_flags INTERFACE_LINK_OPTIONS)
  list(REMOVE_ITEM _nemf_opts -march=native)
  add_library(nemf_baseline_flags INTERFACE)
  target_compile_options(nemf_baseline_flags INTERFACE ${_nemf_opts} -march=x86-64 -mtune=generic)
  if(_nemf_link)
    target_link_options(nemf_baseline_flags INTERFACE ${_nemf_link})
  endif()
  function(nemf_dispatch_dump name)
    add_executable(${name} lib/dispatch_dump.cpp)
    target_link_libraries(${name} PRIVATE nemf::nemf nemf_baseline_flags)
    target_compile_options(${name} PRIVATE ${ARGN})
  endfunction()
  nemf_dispatch_dump(dispatch_dump)
  nemf_dispatch_dump(dispatch_dump_scalar -DNEMF_NO_DISPATCH)
  nemf_dispatch_dump(dispatch_dump_avx2 -mavx2 -mfma -mf16c)
  nemf_dispatch_dump(dispatch_dump_avx512 -mavx512f -mavx512bw -mavx512vl -mavx512dq -mavx2 -mfma -mf16c)
  nemf_dispatch_dump(dispatch_dump_avx512_vnni -mavx512f -mavx512bw -mavx512vl -mavx512dq -mavx512vnni -mavx2 -mfma -mf16c)
  nemf_dispatch_dump(dispatch_dump_native -march=native)
  set(_nemf_dump_models ${PROJECT_SOURCE_DIR}/models/default.nemf ${NEMF_GOLDEN_DIR}/default_int8.nemf
                        ${NEMF_GOLDEN_DIR}/default_f16.nemf ${NEMF_GOLDEN_DIR}/fixed_default_int8.nemf
                        ${NEMF_GOLDEN_DIR}/paper.nemf)
  string(REPLACE ";" "|" _nemf_dump_models "${_nemf_dump_models}")
  foreach(_b scalar avx2 avx512 avx512_vnni native)
    set(_force ${_b})
    if(_b STREQUAL "native")
      set(_force "")
    endif()
    add_test(NAME dispatch_${_b}
             COMMAND ${CMAKE_COMMAND} -DREF=$<TARGET_FILE:dispatch_dump_${_b}> -DDISPATCH=$<TARGET_FILE:dispatch_dump>
                     -DFORCE=${_force} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/dispatch_${_b} "-DMODELS=${_nemf_dump_models}"
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/lib/dispatch_compare.cmake)
    set_tests_properties(dispatch_${_b} PROPERTIES SKIP_REGULAR_EXPRESSION "cannot run" TIMEOUT 600)
  endforeach()
  # As nemf_test_target (tests/CMakeLists.txt), with the baseline flags.
  add_executable(test_kernels_dispatch lib/test_kernels.cpp $<TARGET_OBJECTS:nemf_test_main>)
  target_include_directories(test_kernels_dispatch PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(test_kernels_dispatch PRIVATE nemf::nemf doctest::doctest nemf_baseline_flags Threads::Threads)
  target_compile_definitions(test_kernels_dispatch PRIVATE NEMF_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             NEMF_GOLDEN_DIR="${NEMF_GOLDEN_DIR}" NEMF_ENABLE_ASSERTS)
  if(NEMF_NO_EXCEPTIONS)
    target_compile_options(test_kernels_dispatch PRIVATE -fno-exceptions -fno-rtti)
    target_compile_definitions(test_kernels_dispatch PRIVATE DOCTEST_CONFIG_NO_EXCEPTIONS_BUT_WITH_ALL_ASSERTS)
  endif()
  target_compile_definitions(test_kernels_dispatch PRIVATE NEMF_PRECISION_DIR="${_nemf_kernels_precision_dir}")
  add_test(NAME kernels_dispatch COMMAND test_kernels_dispatch "--test-case-exclude=golden paper*")
  add_test(NAME kernels_golden_paper_dispatch COMMAND test_kernels_dispatch "--test-case=golden paper*")
  set_tests_properties(kernels_golden_paper_dispatch PROPERTIES TIMEOUT 900)
  if(NEMF_GENERATE_GOLDEN)
    set_tests_properties(kernels_golden_paper_dispatch PROPERTIES FIXTURES_REQUIRED golden_paper)
  endif()
endif()
