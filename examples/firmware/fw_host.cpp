// The host side of fw_io.h: the same main.cpp / main_fixed.cpp built for the host print the outputs the
// firmware prints, so that run_qemu.sh can compare them (and tests/lib/run_dsp_check.cmake those of
// tests/lib/dsp_check.cpp).
#include <cstdio>

#include "fw_io.h"

extern "C" void fw_write(const char* text) { std::fputs(text, stdout); }
extern "C" std::uint64_t fw_ticks() { return 0; }
