// The output channel and timer of the firmware examples and of the Cortex-M test images
// (tests/lib/dsp_check.cpp), the same calls on the target and on the host:
//   Cortex-M (fw_runtime.cpp): semihosting output (SYS_WRITE0) and the SysTick counter;
//   host (fw_host.cpp): stdout, and no timer (fw_ticks() returns 0).
// run_qemu.sh compares the lines that start with "out " between the two.
#pragma once
#include <cstdint>

extern "C" void fw_write(const char* text);  // NUL-terminated
extern "C" std::uint64_t fw_ticks();        // SysTick ticks since reset (processor clock); 0 on the host

namespace fw {
// `digits` hexadecimal digits of v (the low ones), then a space.
inline void hex_digits(std::uint64_t v, int digits) {
    char s[18];
    for (int i = 0; i < digits; ++i) s[i] = "0123456789abcdef"[(v >> (4 * (digits - 1 - i))) & 0xFu];
    s[digits] = ' ';
    s[digits + 1] = '\0';
    fw_write(s);
}
inline void hex(std::uint32_t v) { hex_digits(v, 8); }
inline void hex64(std::uint64_t v) { hex_digits(v, 16); }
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
inline void dec_signed(std::int64_t v) {
    if (v < 0) fw_write("-");
    dec(v < 0 ? 0 - static_cast<std::uint64_t>(v) : static_cast<std::uint64_t>(v));
}
// The line run_qemu.sh reads an example's decode time from: "decode ticks T frames F".
inline void decode_ticks(std::uint64_t ticks, std::uint64_t frames) {
    fw_write("decode ticks ");
    dec(ticks);
    fw_write(" frames ");
    dec(frames);
    fw_write("\n");
}
}  // namespace fw
