# The README's quick start compiles and runs as written.
#
# Included from tests/CMakeLists.txt, this file defines the test; run as a script (cmake -P) at build
# time, it writes the test's source: the first ```cpp block of README.md, with its #include lines moved
# to file scope and the rest pasted into the body of
#     void readme_quickstart(const unsigned char* bytes, std::size_t size, const float* z_l, const float* z_g,
#                            void (*log)(const char* format, ...))
# followed by a check that `r` and `s` (the block's last result and status) are ok. main() reads the model
# file into a 64-byte-aligned buffer and passes zero latents of the model's sizes; `log` records a failure.
# The source is regenerated whenever README.md changes, so the build fails if the README's code stops
# compiling, and the test `readme_quickstart` fails if it stops running on tests/fixtures/small_v1.nemf.
if(CMAKE_SCRIPT_MODE_FILE)
  file(READ "${README}" text)
  string(FIND "${text}" "```cpp\n" begin)
  if(begin EQUAL -1)
    message(FATAL_ERROR "${README}: no ```cpp block")
  endif()
  math(EXPR begin "${begin} + 7")
  string(SUBSTRING "${text}" ${begin} -1 text)
  string(FIND "${text}" "```" end)
  string(SUBSTRING "${text}" 0 ${end} block)
  string(REGEX MATCHALL "#include[^\n]*" includes "${block}")
  string(REGEX REPLACE "#include[^\n]*" "" body "${block}")
  string(REPLACE ";" "\n" includes "${includes}")
  file(WRITE "${OUT}" "// Generated from ${README} by tests/lib/readme_quickstart.cmake: do not edit.
#include <cstdarg>
#include <cstddef>
#include <cstdio>
#include <fstream>
#include <vector>
${includes}

namespace {
bool quickstart_ok = false;
void record_failure(const char* format, ...) {
    std::va_list args;
    va_start(args, format);
    std::vfprintf(stderr, format, args);
    va_end(args);
    std::fputc('\\n', stderr);
}
void readme_quickstart(const unsigned char* bytes, std::size_t size, const float* z_l, const float* z_g,
                       void (*log)(const char* format, ...)) {
${body}
    quickstart_ok = r && s == nemf::status::ok;
}
struct alignas(64) cache_line { unsigned char bytes[64]; };
}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) return 2;
    std::ifstream file(argv[1], std::ios::binary | std::ios::ate);
    if (!file) return 2;
    const std::size_t size = static_cast<std::size_t>(file.tellg());
    std::vector<cache_line> storage(size / sizeof(cache_line) + 1);
    file.seekg(0);
    if (!file.read(reinterpret_cast<char*>(storage.data()), static_cast<std::streamsize>(size))) return 2;
    nemf::model probe;  // only for the latent sizes
    if (!nemf::model::create(storage.data()->bytes, size, probe)) return 1;
    std::vector<float> z_l(probe.arch().z_l_size), z_g(probe.arch().z_g_size);
    readme_quickstart(storage.data()->bytes, size, z_l.data(), z_g.data(), record_failure);
    std::printf(\"README quick start: %s\\n\", quickstart_ok ? \"ok\" : \"failed\");
    return quickstart_ok ? 0 : 1;
}
")
  return()
endif()

set(NEMF_QUICKSTART_SOURCE ${CMAKE_CURRENT_BINARY_DIR}/readme_quickstart.cpp)
add_custom_command(OUTPUT ${NEMF_QUICKSTART_SOURCE}
                   COMMAND ${CMAKE_COMMAND} -DREADME=${PROJECT_SOURCE_DIR}/README.md -DOUT=${NEMF_QUICKSTART_SOURCE}
                           -P ${CMAKE_CURRENT_LIST_FILE}
                   DEPENDS ${PROJECT_SOURCE_DIR}/README.md ${CMAKE_CURRENT_LIST_FILE}
                   COMMENT "Extracting the README's quick start")
add_executable(readme_quickstart ${NEMF_QUICKSTART_SOURCE})
target_link_libraries(readme_quickstart PRIVATE nemf::nemf nemf_dev_flags)
if(NEMF_NO_EXCEPTIONS)
  target_compile_options(readme_quickstart PRIVATE -fno-exceptions -fno-rtti)
endif()
add_test(NAME readme_quickstart COMMAND readme_quickstart ${PROJECT_SOURCE_DIR}/tests/fixtures/small_v1.nemf)
