# Latent solver: gradients against PyTorch autograd and finite differences, the solve, bad
# input. The PyTorch reference energy (float64) of the shipped model, and of its f16 and int8 versions
# (nemf_tools.quantize), is generated during the run. Included from tests/CMakeLists.txt.
set(NEMF_DEFAULT_MODEL ${PROJECT_SOURCE_DIR}/models/default.nemf)
if(EXISTS ${NEMF_DEFAULT_MODEL})
  nemf_test(test_solver)
  add_test(NAME solver COMMAND test_solver "--test-case-exclude=*PyTorch*")
  add_test(NAME solver_gradient_pytorch COMMAND test_solver "--test-case=*PyTorch*")
  set_tests_properties(solver solver_gradient_pytorch PROPERTIES TIMEOUT 600)
  if(NEMF_GENERATE_GOLDEN)
    add_test(NAME solver_golden_generate
             COMMAND ${NEMF_PYTHON_TOOLS} -m nemf_tools.latent golden
                     --blob ${NEMF_DEFAULT_MODEL} --out ${NEMF_GOLDEN_DIR}/default.solvgolden)
    set_tests_properties(solver_golden_generate PROPERTIES FIXTURES_SETUP golden_solver TIMEOUT 600)
    set_tests_properties(solver_gradient_pytorch PROPERTIES FIXTURES_REQUIRED golden_solver)
    foreach(p f16 int8)
      set(qmodel ${NEMF_GOLDEN_DIR}/default_${p}.nemf)
      add_test(NAME solver_golden_generate_${p}
               COMMAND ${NEMF_PYTHON_TOOLS} -m nemf_tools.quantize
                       ${NEMF_DEFAULT_MODEL} -o ${qmodel} --precision ${p})
      add_test(NAME solver_golden_generate_${p}_energy
               COMMAND ${NEMF_PYTHON_TOOLS} -m nemf_tools.latent golden
                       --blob ${qmodel} --out ${NEMF_GOLDEN_DIR}/default_${p}.solvgolden)
      set_tests_properties(solver_golden_generate_${p} PROPERTIES FIXTURES_SETUP golden_solver_${p}_model)
      set_tests_properties(solver_golden_generate_${p}_energy PROPERTIES FIXTURES_REQUIRED golden_solver_${p}_model
                           FIXTURES_SETUP golden_solver_${p} TIMEOUT 600)
      add_test(NAME solver_gradient_pytorch_${p} COMMAND test_solver "--test-case=*PyTorch*")
      set_tests_properties(solver_gradient_pytorch_${p} PROPERTIES FIXTURES_REQUIRED golden_solver_${p} TIMEOUT 600
                           ENVIRONMENT "NEMF_SOLVER_MODEL=${qmodel};NEMF_SOLVER_GOLDEN=${NEMF_GOLDEN_DIR}/default_${p}.solvgolden")
    endforeach()
  endif()
endif()
