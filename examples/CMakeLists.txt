# Example programs, built and run by the tests (added from the top-level CMakeLists.txt only when
# NEMF_BUILD_TESTS is on). Each one uses only the public API through the nemf::nemf target.
add_executable(nemf_example_minimal minimal_decode/main.cpp)
target_link_libraries(nemf_example_minimal PRIVATE nemf::nemf nemf_dev_flags)

# The shipped model, decoded at 30 fps: the program fails (non-zero) on any error result.
add_test(NAME example_minimal_decode COMMAND nemf_example_minimal ${PROJECT_SOURCE_DIR}/models/default.nemf)

# Poses in memory -> latents (include/nemf/motion.hpp) -> poses: the round trip of the prior's mean.
add_executable(nemf_example_encode_poses encode_poses/main.cpp)
target_link_libraries(nemf_example_encode_poses PRIVATE nemf::nemf nemf_dev_flags)
add_test(NAME example_encode_poses COMMAND nemf_example_encode_poses ${PROJECT_SOURCE_DIR}/models/default.nemf)

# Many characters per tick in one decode_job, split over two threads.
find_package(Threads REQUIRED)
add_executable(nemf_example_engine engine_characters/main.cpp)
target_link_libraries(nemf_example_engine PRIVATE nemf::nemf Threads::Threads nemf_dev_flags)
add_test(NAME example_engine_characters COMMAND nemf_example_engine ${PROJECT_SOURCE_DIR}/models/default.nemf 32)
