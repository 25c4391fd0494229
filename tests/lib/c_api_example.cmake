# The C example of docs/c_api.md, and the same in README.md, compiles as C99 and runs as written.
#
# Included from lib/c_api_tests.cmake, this file defines the test; run as a script (cmake -P) at build time, it
# writes the test's source: the first ```c block of the document (DOC) pasted into the body of
#     void c_api_example(const void* blob, size_t blob_size, const float* z_l, const float* z_g,
#                        void (*log)(const char* format, ...))
# followed by a record of `err.code` (the block's last status). main() reads the model into a 64-byte-aligned
# buffer and passes zero latents of the model's sizes; the test fails when the block returns early, logs, or
# ends with an error. The source is regenerated whenever the document changes.
if(CMAKE_SCRIPT_MODE_FILE)
  file(READ "${DOC}" text)
  string(FIND "${text}" "```c\n" begin)
  if(begin EQUAL -1)
    message(FATAL_ERROR "${DOC}: no ```c block")
  endif()
  math(EXPR begin "${begin} + 5")
  string(SUBSTRING "${text}" ${begin} -1 text)
  string(FIND "${text}" "```" end)
  string(SUBSTRING "${text}" 0 ${end} body)
  file(WRITE "${OUT}" "/* Generated from ${DOC} by tests/lib/c_api_example.cmake: do not edit. */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include \"nemf/nemf.h\"

static int logged = 0;
static nemf_status last = NEMF_INVALID_MODEL; /* stays so when the block returns early */
static void record_failure(const char* format, ...) {
    va_list args;
    va_start(args, format);
    vfprintf(stderr, format, args);
    va_end(args);
    fputc('\\n', stderr);
    logged = 1;
}
static void c_api_example(const void* blob, size_t blob_size, const float* z_l, const float* z_g,
                          void (*log)(const char* format, ...)) {
${body}
    last = err.code;
}

int main(int argc, char** argv) {
    FILE* f;
    long size;
    unsigned char *mem, *blob;
    float z[4096] = {0};
    if (argc != 2 || (f = fopen(argv[1], \"rb\")) == NULL) return 2;
    if (fseek(f, 0, SEEK_END) != 0 || (size = ftell(f)) <= 0) return 2;
    rewind(f);
    mem = (unsigned char*)malloc((size_t)size + 64);
    if (mem == NULL) return 2;
    blob = (unsigned char*)(((uintptr_t)mem + 63u) / 64u * 64u);
    if (fread(blob, 1, (size_t)size, f) != (size_t)size) return 2;
    fclose(f);
    c_api_example(blob, (size_t)size, z, z, record_failure); /* zero latents (the model's are at most 4096) */
    free(mem);
    printf(\"${DOC} example: %s\\n\", last == NEMF_OK && !logged ? \"ok\" : \"failed\");
    return last == NEMF_OK && !logged ? 0 : 1;
}
")
  return()
endif()

function(nemf_c_example name doc)
  set(source ${CMAKE_CURRENT_BINARY_DIR}/${name}.c)
  add_custom_command(OUTPUT ${source}
                     COMMAND ${CMAKE_COMMAND} -DDOC=${doc} -DOUT=${source} -P ${PROJECT_SOURCE_DIR}/tests/lib/c_api_example.cmake
                     DEPENDS ${doc} ${PROJECT_SOURCE_DIR}/tests/lib/c_api_example.cmake
                     COMMENT "Extracting the C example of ${doc}")
  add_executable(${name} ${source})
  set_target_properties(${name} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  target_link_libraries(${name} PRIVATE nemf::c nemf_dev_flags)
  if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${name} PRIVATE -Wall -Wextra -pedantic)
  endif()
  add_test(NAME ${name} COMMAND ${name} ${PROJECT_SOURCE_DIR}/models/default.nemf)
endfunction()
nemf_c_example(c_api_example ${PROJECT_SOURCE_DIR}/docs/c_api.md)
nemf_c_example(c_api_example_readme ${PROJECT_SOURCE_DIR}/README.md)
