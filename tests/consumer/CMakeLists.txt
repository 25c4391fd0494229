# A tiny project that uses nemf the two ways a user would: add_subdirectory or find_package.
cmake_minimum_required(VERSION 3.16)
project(nemf_consumer LANGUAGES CXX)

set(NEMF_CONSUMER_MODE "find_package" CACHE STRING "subdirectory or find_package")
if(NEMF_CONSUMER_MODE STREQUAL "subdirectory")
  add_subdirectory(${NEMF_ROOT} nemf)
  foreach(opt NEMF_BUILD_TESTS NEMF_BUILD_BENCHMARKS NEMF_BUILD_TOOLS NEMF_INSTALL)
    if(${opt})
      message(FATAL_ERROR "${opt} must default to OFF when nemf is not the top-level project")
    endif()
  endforeach()
else()
  find_package(nemf 0.1 CONFIG REQUIRED)
endif()

add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE nemf::nemf)
