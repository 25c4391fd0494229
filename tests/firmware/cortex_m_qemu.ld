/* A bare image for QEMU's mps2-an385 / mps2-an386 boards (Cortex-M3 / M4: 4 MB of code memory at 0,
   4 MB of RAM at 0x20000000), for the tests run under emulation (tests/firmware/README.md). QEMU's ELF
   loader writes .data straight into RAM, so the start-up code copies nothing; it zeroes .bss. */
ENTRY(nemf_test_reset)
MEMORY
{
  CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
SECTIONS
{
  .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) . = ALIGN(8); } > CODE
  .ARM.exidx : { *(.ARM.exidx*) } > CODE
  .data : { *(.data*) } > RAM
  .bss (NOLOAD) : { . = ALIGN(8); __bss_start = .; *(.bss*) *(COMMON) . = ALIGN(8); __bss_end = .; } > RAM
  __stack_top = ORIGIN(RAM) + LENGTH(RAM);
}
