// Startup and I/O of the firmware examples on Cortex-M0/M3/M4F/M7 under QEMU (run_qemu.sh), and of the
// Cortex-M test images of the test firmware_dsp and benchmarks/cortex_m_dsp.sh (tests/lib/dsp_check.cpp):
// - the vector table (initial stack pointer, reset, and every fault to fault_handler);
// - reset: enables the FPU where there is one, copies .data from flash, zeroes .bss, paints the stack
//   region with a pattern, runs the static constructors and main(), then reports the peak stack (the
//   lowest word that no longer holds the pattern) and exits through semihosting with main's verdict;
// - a fault prints its stacked PC and exits with failure instead of locking up;
// - fw_write: semihosting SYS_WRITE0; fw_ticks: SysTick on the processor clock, extended to 64 bits by
//   its wrap interrupt.
// Semihosting traps with BKPT 0xAB, so QEMU needs -semihosting-config enable=on,target=native; without
// it the BKPT faults and the run ends at run_qemu.sh's timeout.
#include <cstddef>
#include <cstdint>

#include "fw_io.h"

extern "C" {
// Linker script symbols (mps2.ld, microbit.ld, sections.ld).
extern std::uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_limit, __stack_top;
extern void (*__init_array_start[])(), (*__init_array_end[])();
int main();
void reset_handler();
void fault_entry();
void systick_handler();
}

namespace {
constexpr std::uint32_t paint = 0xA5C3E1F7u;
constexpr int sys_write0 = 0x04, sys_exit = 0x18;
constexpr std::uint32_t exit_ok = 0x20026u;     // ADP_Stopped_ApplicationExit: QEMU exits with 0
constexpr std::uint32_t exit_error = 0x20023u;  // ADP_Stopped_RunTimeErrorUnknown: QEMU exits with 1

int semihost(int op, const void* arg) {
    register int r0 asm("r0") = op;
    register const void* r1 asm("r1") = arg;
    asm volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
[[noreturn]] void fw_exit(bool ok) {
    semihost(sys_exit, reinterpret_cast<const void*>(static_cast<std::uintptr_t>(ok ? exit_ok : exit_error)));
    for (;;) {
    }
}

volatile std::uint32_t& reg(std::uintptr_t a) { return *reinterpret_cast<volatile std::uint32_t*>(a); }
constexpr std::uintptr_t syst_csr = 0xE000E010u, syst_rvr = 0xE000E014u, syst_cvr = 0xE000E018u;
constexpr std::uint32_t systick_reload = 0x00FFFFFFu;
volatile std::uint32_t systick_wraps = 0;
}  // namespace

extern "C" void fw_write(const char* text) { semihost(sys_write0, text); }

extern "C" std::uint64_t fw_ticks() {
    std::uint32_t wraps, current;
    do {  // a wrap between the two reads shows as a changed wrap count: read again
        wraps = systick_wraps;
        current = reg(syst_cvr);
    } while (wraps != systick_wraps);
    return (std::uint64_t{wraps} + 1) * (systick_reload + 1) - current;  // counts down from the reload
}

extern "C" void systick_handler() { systick_wraps = systick_wraps + 1; }

// The stacked exception frame: r0-r3, r12, lr, pc, xpsr.
extern "C" [[noreturn]] void fault_report(const std::uint32_t* frame) {
    std::uint32_t ipsr;
    asm volatile("mrs %0, ipsr" : "=r"(ipsr));
    fw_write("FAULT exception ");
    fw::dec(ipsr & 0x1FFu);
    fw_write(" pc ");
    fw::hex(frame[6]);
    fw_write("lr ");
    fw::hex(frame[5]);
    fw_write("\n");
    fw_exit(false);
}

// Hands fault_report the main stack's exception frame (the examples never use the process stack).
extern "C" __attribute__((naked)) void fault_entry() {
    asm volatile(
        "mrs r0, msp\n"
        "ldr r1, =fault_report\n"
        "bx r1\n");
}

namespace {
// A loop of `n` iterations of two instructions (subs, bne).
__attribute__((noinline)) void spin(std::uint32_t n) {
#if defined(__thumb2__)
    asm volatile(
        "1: subs %0, %0, #1\n"
        "   bne 1b\n"
        : "+l"(n)::"cc");
#else  // GCC hands Thumb-1 inline assembly over in divided syntax
    asm volatile(
        ".syntax unified\n"
        "1: subs %0, %0, #1\n"
        "   bne 1b\n"
        ".syntax divided\n"
        : "+l"(n)::"cc");
#endif
}

// SysTick ticks for 2,000,000 instructions: the difference of two loops (1,100,000 and 100,000 iterations),
// so that the call and timer reads cancel. With -icount shift=0 QEMU's virtual clock advances 1 ns per
// instruction; run_qemu.sh and benchmarks/cortex_m_dsp.sh turn ticks into instructions with this ratio.
void calibrate() {
    std::uint64_t t0 = fw_ticks();
    spin(100000);
    std::uint64_t t1 = fw_ticks();
    spin(1100000);
    std::uint64_t t2 = fw_ticks();
    fw_write("calibration ");
    fw::dec((t2 - t1) - (t1 - t0));
    fw_write(" ticks per 2000000 instructions\n");
}
}  // namespace

extern "C" void reset_handler() {
#if defined(__ARM_FP)
    reg(0xE000ED88u) = reg(0xE000ED88u) | (0xFu << 20);  // CPACR: CP10, CP11 full access
    asm volatile("dsb\n isb" ::: "memory");
#endif
    for (std::uint32_t *s = &__data_load, *d = &__data_start; d < &__data_end;) *d++ = *s++;
    for (std::uint32_t* d = &__bss_start; d < &__bss_end;) *d++ = 0;
    std::uint32_t* sp;
    asm volatile("mov %0, sp" : "=r"(sp));
    for (std::uint32_t* p = &__stack_limit; p < sp - 16;) *p++ = paint;  // 64 bytes below this frame

    reg(syst_rvr) = systick_reload;
    reg(syst_cvr) = 0;
    reg(syst_csr) = 7;  // enable, wrap interrupt, processor clock
    spin(64);           // the counter reads 0 until its first reload: let it start before fw_ticks reads it

    calibrate();
    for (auto f = __init_array_start; f != __init_array_end; ++f) (*f)();
    const int rc = main();

    const std::uint32_t* p = &__stack_limit;
    while (p < &__stack_top && *p == paint) ++p;
    fw_write("stack peak ");
    fw::dec(static_cast<std::uint64_t>(reinterpret_cast<std::uintptr_t>(&__stack_top) - reinterpret_cast<std::uintptr_t>(p)));
    fw_write("bytes of ");
    fw::dec(static_cast<std::uint64_t>(reinterpret_cast<std::uintptr_t>(&__stack_top) -
                                       reinterpret_cast<std::uintptr_t>(&__stack_limit)));
    fw_write(p == &__stack_limit ? "(OVERFLOW: the whole stack region was used)\n" : "\n");
    fw_write(rc == 0 ? "exit ok\n" : "exit FAILED\n");
    fw_exit(rc == 0 && p != &__stack_limit);
}

// Cortex-M vector table: initial SP, then the handlers; all faults and unused IRQs report and exit.
__attribute__((section(".isr_vector"), used)) void (*const vector_table[48])() = {
    reinterpret_cast<void (*)()>(&__stack_top),
    reset_handler,
    fault_entry, fault_entry, fault_entry, fault_entry, fault_entry,  // NMI, HardFault, MemManage, BusFault, UsageFault
    nullptr, nullptr, nullptr, nullptr,
    fault_entry,  // SVCall
    fault_entry,  // DebugMon
    nullptr,
    fault_entry,  // PendSV
    systick_handler,
    fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry,
    fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry,
    fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry,
    fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry, fault_entry,
};
