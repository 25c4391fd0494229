/* QEMU mps2-an385 (Cortex-M3), mps2-an386 (M4F), mps2-an500 (M7): ZBT SSRAM1 at 0x00000000 (4 MB, holds
   the image: QEMU loads the ELF there and the core boots from its vector table), SSRAM2/3 at 0x20000000
   (4 MB, of which the examples use the first 256 KB for data, bss and stack). */
MEMORY
{
  FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
  RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 256K
}
INCLUDE sections.ld
