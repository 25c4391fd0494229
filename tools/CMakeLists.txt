# The nemf command-line tool. Tools are never needed by consumers of the headers.
find_package(CLI11 CONFIG QUIET)
if(NOT CLI11_FOUND)
  message(FATAL_ERROR "The nemf tool needs CLI11. On Debian/Ubuntu: sudo apt-get install libcli11-dev, "
                      "or configure with -DNEMF_BUILD_TOOLS=OFF")
endif()
find_package(nlohmann_json 3 CONFIG QUIET)
if(NOT nlohmann_json_FOUND)
  message(FATAL_ERROR "The nemf tool needs nlohmann/json. On Debian/Ubuntu: sudo apt-get install nlohmann-json3-dev, "
                      "or configure with -DNEMF_BUILD_TOOLS=OFF")
endif()

add_executable(nemf_cli nemf_cli.cpp)
set_target_properties(nemf_cli PROPERTIES OUTPUT_NAME nemf)
target_link_libraries(nemf_cli PRIVATE nemf::nemf CLI11::CLI11 nlohmann_json::nlohmann_json nemf_dev_flags)
