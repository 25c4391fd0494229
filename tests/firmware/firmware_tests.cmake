# Tests on emulated Cortex-M cores (tests/firmware/README.md): with arm-none-eabi-g++ (Debian
# gcc-arm-none-eabi, libstdc++-arm-none-eabi-newlib) and qemu-system-arm (qemu-system-arm) on the path.
find_program(NEMF_ARM_CXX arm-none-eabi-g++)
find_program(NEMF_QEMU_SYSTEM_ARM qemu-system-arm)
if(NOT CMAKE_CROSSCOMPILING AND NEMF_ARM_CXX AND NEMF_QEMU_SYSTEM_ARM)
  # The DSP integer kernels (Cortex-M4 on mps2-an386, M7 on mps2-an500) against the generic ones (the
  # M4 with NEMF_FORCE_SCALAR; the M3 on mps2-an385, which has no DSP extension) and the host build.
  add_test(NAME firmware_dsp
           COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/firmware_dsp
                   -DMODEL=${PROJECT_SOURCE_DIR}/tests/fixtures/small_v2_int8_fxpt.nemf -DPYTHON=${NEMF_PYTHON}
                   -DARM_CXX=${NEMF_ARM_CXX} -DQEMU=${NEMF_QEMU_SYSTEM_ARM} -DHOST_CXX=${CMAKE_CXX_COMPILER}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/firmware/run_dsp_check.cmake)
  set_tests_properties(firmware_dsp PROPERTIES TIMEOUT 600)
endif()
