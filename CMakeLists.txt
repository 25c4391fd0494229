cmake_minimum_required(VERSION 3.16)

project(nemf VERSION 0.1.0 DESCRIPTION "Neural Motion Fields runtime (header-only C++17)" LANGUAGES CXX)

# Options default on only when nemf is the top-level project (doctest / nlohmann_json rule), so a
# parent that add_subdirectory()s us builds nothing but the INTERFACE target.
if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  set(NEMF_MAIN_PROJECT ON)
else()
  set(NEMF_MAIN_PROJECT OFF)
endif()
if(POLICY CMP0077)
  cmake_policy(SET CMP0077 NEW)  # parents may preset our options with set()
endif()

option(NEMF_BUILD_TESTS "Build the nemf tests" ${NEMF_MAIN_PROJECT})
option(NEMF_BUILD_BENCHMARKS "Build the nemf benchmarks" ${NEMF_MAIN_PROJECT})
option(NEMF_BUILD_TOOLS "Build the nemf command-line tool" ${NEMF_MAIN_PROJECT})
option(NEMF_INSTALL "Generate the install target" ${NEMF_MAIN_PROJECT})
option(NEMF_BUILD_FUZZERS "Build the libFuzzer targets (needs clang)" OFF)
option(NEMF_NO_EXCEPTIONS "Build the tests with -fno-exceptions -fno-rtti" OFF)
set(NEMF_SANITIZE "" CACHE STRING "Sanitizers for tests and tools, e.g. address,undefined")

include(GNUInstallDirs)

# Cross builds (aarch64 under qemu, firmware) must not see the host's /usr/include: they point this at a
# folder that holds only the header-only dependencies (glm/, doctest/) instead of using find_package.
set(NEMF_HEADER_DEPS_DIR "" CACHE PATH "Folder with glm/ and doctest/ headers, used instead of find_package")
if(NEMF_HEADER_DEPS_DIR)
  foreach(dep glm::glm doctest::doctest)
    if(NOT TARGET ${dep})
      add_library(${dep} INTERFACE IMPORTED)
      set_target_properties(${dep} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES ${NEMF_HEADER_DEPS_DIR})
    endif()
  endforeach()
  set(glm_FOUND TRUE)
  set(doctest_FOUND TRUE)
else()
  find_package(glm CONFIG QUIET)
endif()
if(NOT glm_FOUND OR NOT TARGET glm::glm)
  message(FATAL_ERROR "nemf needs GLM (>= 0.9.9). On Debian/Ubuntu: sudo apt-get install libglm-dev")
endif()

add_library(nemf INTERFACE)
add_library(nemf::nemf ALIAS nemf)
target_compile_features(nemf INTERFACE cxx_std_17)
target_include_directories(nemf INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(nemf INTERFACE glm::glm)

# Flags for our own targets only (never forced on a parent project). NEMF_NATIVE builds our tests,
# benchmarks and tools for this machine's CPU, so that they exercise the SIMD kernels it supports
# (consumers choose their own flags; the headers pick the kernels from the compiler's macros).
# Off by default when cross-compiling (the build machine is not the target).
if(NEMF_MAIN_PROJECT AND NOT CMAKE_CROSSCOMPILING)
  set(NEMF_NATIVE_DEFAULT ON)
else()
  set(NEMF_NATIVE_DEFAULT OFF)
endif()
option(NEMF_NATIVE "Build nemf's own tests, benchmarks and tools with -march=native" ${NEMF_NATIVE_DEFAULT})
add_library(nemf_dev_flags INTERFACE)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(nemf_dev_flags INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion)
  if(NEMF_NATIVE)
    include(CheckCXXCompilerFlag)
    check_cxx_compiler_flag(-march=native NEMF_COMPILER_HAS_MARCH_NATIVE)
    if(NEMF_COMPILER_HAS_MARCH_NATIVE)
      target_compile_options(nemf_dev_flags INTERFACE -march=native)
    endif()
  endif()
endif()
if(NEMF_SANITIZE)
  target_compile_options(nemf_dev_flags INTERFACE -fsanitize=${NEMF_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  target_link_options(nemf_dev_flags INTERFACE -fsanitize=${NEMF_SANITIZE})
endif()

# The C API (include/nemf/nemf.h): a static library compiled from one C++ translation unit that includes
# nemf/detail/c_api_impl.hpp. EXCLUDE_FROM_ALL: built only for a target that links nemf::c.
file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/nemf_c_api.cpp CONTENT "#include \"nemf/detail/c_api_impl.hpp\"\n")
add_library(nemf_c STATIC EXCLUDE_FROM_ALL ${CMAKE_CURRENT_BINARY_DIR}/nemf_c_api.cpp)
add_library(nemf::c ALIAS nemf_c)
target_include_directories(nemf_c PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(nemf_c PRIVATE nemf::nemf nemf_dev_flags)
if(NEMF_NO_EXCEPTIONS)
  target_compile_options(nemf_c PRIVATE -fno-exceptions -fno-rtti)
endif()

if(NEMF_INSTALL)
  include(CMakePackageConfigHelpers)
  install(DIRECTORY include/nemf DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS nemf EXPORT nemfTargets)
  set(NEMF_CMAKE_DIR ${CMAKE_INSTALL_DATADIR}/cmake/nemf)
  install(EXPORT nemfTargets NAMESPACE nemf:: DESTINATION ${NEMF_CMAKE_DIR})
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/nemfConfig.cmake.in [[
@PACKAGE_INIT@
include(CMakeFindDependencyMacro)
find_dependency(glm CONFIG)
include("${CMAKE_CURRENT_LIST_DIR}/nemfTargets.cmake")
check_required_components(nemf)
]])
  configure_package_config_file(${CMAKE_CURRENT_BINARY_DIR}/nemfConfig.cmake.in
    ${CMAKE_CURRENT_BINARY_DIR}/nemfConfig.cmake INSTALL_DESTINATION ${NEMF_CMAKE_DIR})
  if(CMAKE_VERSION VERSION_GREATER_EQUAL 3.14)
    set(NEMF_ARCH_INDEPENDENT ARCH_INDEPENDENT)  # header-only: fine for 32-bit consumers too
  endif()
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/nemfConfigVersion.cmake
    COMPATIBILITY SameMajorVersion ${NEMF_ARCH_INDEPENDENT})
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/nemfConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/nemfConfigVersion.cmake
    DESTINATION ${NEMF_CMAKE_DIR})
endif()

# Motion I/O (BVH) and preparation for the tools, tests and benchmarks: not part of nemf::nemf, never
# installed. Each of the three options works alone and in any combination (tests/tools/build_options_test.cmake).
if(NEMF_BUILD_TOOLS OR NEMF_BUILD_TESTS OR NEMF_BUILD_BENCHMARKS)
  include(${CMAKE_CURRENT_SOURCE_DIR}/tools/motion/motion.cmake)
endif()

if(NEMF_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(NEMF_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(NEMF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(examples)
endif()
