# Per-frame decode cost. The full harness (probes, peers, ratios) is benchmarks/run; nothing here is
# a test and no test asserts a time.
add_executable(decode_bench decode_bench.cpp)
target_link_libraries(decode_bench PRIVATE nemf::nemf nemf_dev_flags)

add_executable(nemf_bench nemf_bench.cpp)
target_link_libraries(nemf_bench PRIVATE nemf::nemf nemf_dev_flags)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(nemf_bench PRIVATE -ffp-contract=fast)  # the FMA probe
endif()
# The same with baseline x86-64 flags, as an engine ships: the kernels are chosen at run time
# (include/nemf/detail/kernels/dispatch.hpp); benchmarks/run records it as runtime "nemf-portable".
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64" AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  add_executable(nemf_bench_portable nemf_bench.cpp)
  target_link_libraries(nemf_bench_portable PRIVATE nemf::nemf)  # not nemf_dev_flags: no -march=native
  target_compile_options(nemf_bench_portable PRIVATE -ffp-contract=fast -march=x86-64 -mtune=generic)
  target_compile_definitions(nemf_bench_portable PRIVATE NEMF_BENCH_PORTABLE)
endif()

# Small jobs (1..16 frames or characters per call) against one-frame calls.
add_executable(small_jobs small_jobs.cpp)
target_link_libraries(small_jobs PRIVATE nemf::nemf nemf_dev_flags)

# The hand-written Eigen 3.4 baseline, when libeigen3-dev is installed (benchmarks/run reports it as
# skipped otherwise).
find_package(Eigen3 3.4 CONFIG QUIET)
if(TARGET Eigen3::Eigen)
  add_executable(eigen_mlp eigen_mlp.cpp)
  target_link_libraries(eigen_mlp PRIVATE nemf::nemf Eigen3::Eigen nemf_dev_flags)
  target_compile_options(eigen_mlp PRIVATE -Wno-conversion -Wno-shadow -Wno-maybe-uninitialized -Wno-uninitialized)  # GCC 12 false positives inside Eigen
endif()

# Latent-solver cost; benchmarks/solver_speed runs it beside the PyTorch reference.
add_executable(solver_bench solver_bench.cpp)
target_link_libraries(solver_bench PRIVATE nemf::nemf nemf_dev_flags)
# Re-navigating cost; benchmarks/renavigate_speed runs it beside the PyTorch reference.
add_executable(renavigate_bench renavigate_bench.cpp)
target_link_libraries(renavigate_bench PRIVATE nemf::nemf nemf_dev_flags)

# In-betweening evaluation on the shipped model's validation clips: SLERP,
# inertialization and NeMF; needs the motion tools and nlohmann/json. Run by hand (see its header).
find_package(nlohmann_json 3 CONFIG QUIET)
find_package(CLI11 CONFIG QUIET)
if(TARGET nemf_motion AND nlohmann_json_FOUND AND CLI11_FOUND)
  add_executable(inbetween_eval inbetween_eval.cpp)
  target_link_libraries(inbetween_eval PRIVATE nemf_motion nlohmann_json::nlohmann_json CLI11::CLI11 nemf_dev_flags)
endif()
