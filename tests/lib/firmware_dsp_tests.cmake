# firmware_dsp: the integer kernels and the integer-only decoder on emulated Cortex-M cores, defined when
# arm-none-eabi-g++ (Debian gcc-arm-none-eabi, libstdc++-arm-none-eabi-newlib) and qemu-system-arm (Debian
# qemu-system-arm) are on the path. run_dsp_check.cmake builds dsp_check.cpp for the host and as bare images
# for QEMU's MPS2 boards, linked with the firmware examples' start-up, semihosting output, SysTick timer and
# memory map (examples/firmware/fw_runtime.cpp, fw_io.h, mps2.ld): a Cortex-M3 (mps2-an385, no DSP
# extension), a Cortex-M4 (mps2-an386) with the DSP kernels and with NEMF_FORCE_SCALAR (the generic loops),
# and a Cortex-M7 (mps2-an500). It runs each and fails unless all exit with 0 and print the same results:
# kernels::dot_i8_i16 equal to a plain int64 loop over 822 shapes (strides, unaligned rows, tails, the chunk
# bounds at extreme values, both accumulate modes) and the same hash of the integer-only decoder's heads for
# fixtures/small_v2_int8_fxpt.nemf. The M4 and M7 images must have used the DSP kernels, the others must not.
# benchmarks/cortex_m_dsp.sh runs the same images with the shipped model for instructions per frame.
find_program(NEMF_ARM_CXX arm-none-eabi-g++)
find_program(NEMF_QEMU_SYSTEM_ARM qemu-system-arm)
if(NOT CMAKE_CROSSCOMPILING AND NEMF_ARM_CXX AND NEMF_QEMU_SYSTEM_ARM)
  # The DSP integer kernels (Cortex-M4 on mps2-an386, M7 on mps2-an500) against the generic ones (the
  # M4 with NEMF_FORCE_SCALAR; the M3 on mps2-an385, which has no DSP extension) and the host build.
  add_test(NAME firmware_dsp
           COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/firmware_dsp
                   -DMODEL=${PROJECT_SOURCE_DIR}/tests/fixtures/small_v2_int8_fxpt.nemf -DPYTHON=${NEMF_PYTHON}
                   -DARM_CXX=${NEMF_ARM_CXX} -DQEMU=${NEMF_QEMU_SYSTEM_ARM} -DHOST_CXX=${CMAKE_CXX_COMPILER}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/lib/run_dsp_check.cmake)
  set_tests_properties(firmware_dsp PROPERTIES TIMEOUT 600)
endif()
