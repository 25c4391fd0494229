# The C API (include/nemf/nemf.h) from C: test_c_api.c is compiled as C99 by the C compiler and linked with
# nemf::c; c_api_reference.cpp computes the same results with the C++ API for the byte-for-byte comparison.
# Included from tests/CMakeLists.txt.
enable_language(C)
add_executable(test_c_api lib/test_c_api.c lib/c_api_reference.cpp)
set_target_properties(test_c_api PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_link_libraries(test_c_api PRIVATE nemf::c nemf::nemf nemf_dev_flags)
target_include_directories(test_c_api PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/lib)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(test_c_api PRIVATE $<$<COMPILE_LANGUAGE:C>:-Wall -Wextra -pedantic>)
endif()
if(NEMF_NO_EXCEPTIONS)
  target_compile_options(test_c_api PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-fno-exceptions -fno-rtti>)
endif()
# The allocation count replaces malloc through glibc's __libc_* entry points; sanitizers replace it themselves.
if(NOT NEMF_SANITIZE AND CMAKE_SYSTEM_NAME STREQUAL "Linux")
  target_compile_definitions(test_c_api PRIVATE NEMF_C_TEST_COUNT_ALLOCATIONS)
endif()
add_test(NAME c_api COMMAND test_c_api ${PROJECT_SOURCE_DIR}/models/default.nemf)
# The decode comparisons and misuse checks again on int8 and int16 weights (fixtures without encoders).
add_test(NAME c_api_int8 COMMAND test_c_api ${CMAKE_CURRENT_SOURCE_DIR}/fixtures/small_v3_int8.nemf)
add_test(NAME c_api_int16 COMMAND test_c_api ${CMAKE_CURRENT_SOURCE_DIR}/fixtures/small_v2_int16_fxpt.nemf)

# nemf.h compiles on its own, twice, as C99 (pedantic) and as C++: built, not run.
set(c_header_check ${CMAKE_CURRENT_BINARY_DIR}/header_check/nemf_h)
file(CONFIGURE OUTPUT ${c_header_check}.c CONTENT "#include \"nemf/nemf.h\"\n#include \"nemf/nemf.h\"\n")
file(CONFIGURE OUTPUT ${c_header_check}.cpp CONTENT "#include \"nemf/nemf.h\"\n#include \"nemf/nemf.h\"\n")
add_library(nemf_c_header_check OBJECT ${c_header_check}.c ${c_header_check}.cpp)
set_target_properties(nemf_c_header_check PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_include_directories(nemf_c_header_check PRIVATE ${PROJECT_SOURCE_DIR}/include)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(nemf_c_header_check PRIVATE -Wall -Wextra -pedantic)
endif()

# The example of docs/c_api.md, compiled as C99 and run.
include(${CMAKE_CURRENT_LIST_DIR}/c_api_example.cmake)
