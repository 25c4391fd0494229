# Storage precisions (weights_format.md §5.2). Included from tests/CMakeLists.txt after
# speed_tests.cmake (it uses nemf_scalar_test).
#
# The quantized models and their references are made by the Python tools during the run, never committed
# (except the small format-v2 fixture tests/fixtures/small_v2_int8.*):
#   small_P          nemf_tools.golden --config small --precision P: the golden is the reference network run on
#                    the stored (quantized) weights -> exactness of the runtime's f16/bf16/int16/int8 kernels;
#   default_dense    nemf_tools.golden --from-blob models/default.nemf --dense-grid 512 --cases 4 --all-precisions;
#   paper_dense      nemf_tools.golden --config paper --seed 1 --dense-grid 256 --cases 2 --all-precisions:
#                    the golden is the f32 network's; every precision's accuracy against it (MRE / MPE).
# nemf_tools.golden's default --calibrate gptq (nemf_tools.calibrate) chooses the int8 / int16 integers of all
# of them (and corrects the biases); the small_P goldens are made from the stored weights either way.
set(NEMF_PRECISION_DIR "${CMAKE_CURRENT_BINARY_DIR}/precision" CACHE PATH "Where the generated precision models live")

nemf_test(test_precision)
nemf_scalar_test(test_precision_scalar test_precision.cpp)
target_compile_definitions(test_precision PRIVATE NEMF_PRECISION_DIR="${NEMF_PRECISION_DIR}")
target_compile_definitions(test_precision_scalar PRIVATE NEMF_PRECISION_DIR="${NEMF_PRECISION_DIR}")

# With NEMF_GENERATE_GOLDEN off (the noexcept, sanitizer and aarch64 stages of tools/run_tests.sh) nothing is
# generated: the tests read the models the release build made, from NEMF_PRECISION_DIR.
if(NEMF_GENERATE_GOLDEN)
  set(_gen ${NEMF_PYTHON_TOOLS} -m nemf_tools.golden)
  foreach(p f16 bf16 int16 int8)
    add_test(NAME precision_generate_small_${p}
             COMMAND ${_gen} --config small --seed 7 --precision ${p} --no-checkpoint --out-dir ${NEMF_PRECISION_DIR} --name small_${p})
    set_tests_properties(precision_generate_small_${p} PROPERTIES FIXTURES_SETUP precision_small TIMEOUT 300)
  endforeach()
  # A mixed blob: int8 with the local head and the block it reads in int16 (nemf_tools.convert --int16-head).
  add_test(NAME precision_generate_small_int8_int16head
           COMMAND ${_gen} --config small --seed 7 --precision int8 --int16-head --no-checkpoint --out-dir ${NEMF_PRECISION_DIR}
                   --name small_int8_int16head)
  set_tests_properties(precision_generate_small_int8_int16head PROPERTIES FIXTURES_SETUP precision_small TIMEOUT 300)
  add_test(NAME precision_generate_default
           COMMAND ${_gen} --from-blob ${PROJECT_SOURCE_DIR}/models/default.nemf --seed 5 --dense-grid 512 --cases 4
                   --all-precisions --out-dir ${NEMF_PRECISION_DIR} --name default_dense)
  add_test(NAME precision_generate_paper
           COMMAND ${_gen} --config paper --seed 1 --dense-grid 256 --cases 2 --all-precisions --no-checkpoint
                   --out-dir ${NEMF_PRECISION_DIR} --name paper_dense)
  set_tests_properties(precision_generate_default PROPERTIES FIXTURES_SETUP precision_default TIMEOUT 300)
  set_tests_properties(precision_generate_paper PROPERTIES FIXTURES_SETUP precision_paper TIMEOUT 900)
endif()

foreach(variant "" _scalar)
  add_test(NAME precision${variant} COMMAND test_precision${variant} "--test-case-exclude=paper*")
  add_test(NAME precision_paper${variant} COMMAND test_precision${variant} "--test-case=paper*")
  set_tests_properties(precision${variant} PROPERTIES FIXTURES_REQUIRED "precision_small;precision_default" TIMEOUT 600)
  set_tests_properties(precision_paper${variant} PROPERTIES FIXTURES_REQUIRED precision_paper TIMEOUT 900)
endforeach()
