# Per-frame decode cost. The full harness (peers, precisions, limits) is benchmarks/run.
add_executable(decode_bench decode_bench.cpp)
target_link_libraries(decode_bench PRIVATE nemf::nemf nemf_dev_flags)
