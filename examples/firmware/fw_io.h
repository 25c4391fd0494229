// The firmware examples' output channel and timer, the same calls on the target and on the host:
//   Cortex-M (fw_runtime.cpp): semihosting output (SYS_WRITE0) and the SysTick counter;
//   host (fw_host.cpp): stdout, and no timer (fw_ticks() returns 0).
// run_qemu.sh compares the lines that start with "out " between the two.
#pragma once
#include <cstdint>

extern "C" void fw_write(const char* text);  // NUL-terminated
extern "C" std::uint64_t fw_ticks();        // SysTick ticks since reset (processor clock); 0 on the host

namespace fw {
inline void hex(std::uint32_t v) {
    char s[10];
    for (int i = 0; i < 8; ++i) s[i] = "0123456789abcdef"[(v >> (28 - 4 * i)) & 0xFu];
    s[8] = ' ';
    s[9] = '\0';
    fw_write(s);
}
inline void dec(std::uint64_t v) {
    char s[24];
    int n = 23;
    s[n] = '\0';
    do {
        s[--n] = static_cast<char>('0' + v % 10);
        v /= 10;
    } while (v != 0);
    fw_write(s + n);
}
}  // namespace fw
