// run_qemu.sh's check of the fault path of fw_runtime.cpp: a read from an unmapped address must end the run
// with "FAULT exception 3 pc ..." and a failing exit status, not a lock-up.
#include "fw_io.h"

int main() {
    fw_write("reading an unmapped address\n");
    return *reinterpret_cast<volatile int*>(0xE0100000u);  // above the private peripheral bus: bus fault
}
