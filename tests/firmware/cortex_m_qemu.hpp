// Start-up, output and exit for the test images run on QEMU's Cortex-M boards (mps2-an385 / an386) with
// semihosting (qemu-system-arm -semihosting-config enable=on,target=native): the vector table, a reset
// handler that zeroes .bss and calls main, text output (SYS_WRITE0) and the exit status (SYS_EXIT: 0
// when main returns 0, 1 otherwise and on any fault). Include it in exactly one translation unit, with
// cortex_m_qemu.ld; link with -nostartfiles.
#pragma once

#include <cstdint>

int main();

namespace nemf_test {
inline std::uint32_t semihost(std::uint32_t op, const void* arg) {
    register std::uint32_t r0 __asm__("r0") = op;
    register const void* r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
inline void write(const char* s) { semihost(0x04, s); }  // SYS_WRITE0
[[noreturn]] inline void exit(bool ok) {
    semihost(0x18, reinterpret_cast<const void*>(ok ? 0x20026u : 0x20023u));  // ApplicationExit / RunTimeErrorUnknown
    for (;;) {}
}
// SysTick on the core clock, counting down from 2^24 - 1. On mps2-an385 / an386 (25 MHz) under qemu
// -icount shift=S one tick is 40 / 2^S instructions (a loop of 2,000,000 instructions reads 50,000 ticks
// at shift 0, 400,001 at shift 3).
inline void systick_start() {
    *reinterpret_cast<volatile std::uint32_t*>(0xE000E014u) = 0xFFFFFFu;  // reload
    *reinterpret_cast<volatile std::uint32_t*>(0xE000E018u) = 0;          // current value
    *reinterpret_cast<volatile std::uint32_t*>(0xE000E010u) = 5;          // enable, core clock, no interrupt
}
inline std::uint32_t systick_now() { return *reinterpret_cast<volatile std::uint32_t*>(0xE000E018u); }
}  // namespace nemf_test

extern "C" {
extern std::uint32_t __bss_start, __bss_end, __stack_top;
[[noreturn]] void nemf_test_reset() {
    for (std::uint32_t* p = &__bss_start; p < &__bss_end; ++p) *p = 0;
    nemf_test::exit(main() == 0);
}
[[noreturn]] void nemf_test_fault() {
    nemf_test::write("fault\n");
    nemf_test::exit(false);
}
__attribute__((section(".vectors"), used)) const void* const nemf_test_vectors[7] = {
    &__stack_top, reinterpret_cast<const void*>(&nemf_test_reset), reinterpret_cast<const void*>(&nemf_test_fault),
    reinterpret_cast<const void*>(&nemf_test_fault), reinterpret_cast<const void*>(&nemf_test_fault),
    reinterpret_cast<const void*>(&nemf_test_fault), reinterpret_cast<const void*>(&nemf_test_fault)};
}
