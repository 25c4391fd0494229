# The nemf command-line tool. Tools are never needed by consumers of the headers: without CLI11 or
# nlohmann/json the tool is skipped with a warning and the library, tests and benchmarks still build.
find_package(CLI11 CONFIG QUIET)
find_package(nlohmann_json 3 CONFIG QUIET)
if(NOT CLI11_FOUND OR NOT nlohmann_json_FOUND)
  message(WARNING "The nemf tool needs CLI11 and nlohmann/json (Debian/Ubuntu: sudo apt-get install libcli11-dev "
                  "nlohmann-json3-dev); it is not built. Configure with -DNEMF_BUILD_TOOLS=OFF to silence this.")
  return()
endif()

add_executable(nemf_cli nemf_cli.cpp)
set_target_properties(nemf_cli PROPERTIES OUTPUT_NAME nemf)
target_link_libraries(nemf_cli PRIVATE nemf::nemf nemf_motion CLI11::CLI11 nlohmann_json::nlohmann_json nemf_dev_flags)
