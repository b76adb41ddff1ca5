/* A bare-metal Cortex-M image for QEMU's MPS2 boards (mps2-an386: Cortex-M4F, mps2-an500:
 * Cortex-M7): code and constants in the 4 MiB SSRAM at 0, data, bss and the stack in the
 * SSRAM at 0x20000000. Used by the embedded export's tests and benchmark. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 256K
}
ENTRY(reset_handler)
SECTIONS
{
    .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
    .ARM.exidx : { *(.ARM.exidx*) } > FLASH
    .data : { __data_start = .; *(.data*) . = ALIGN(4); __data_end = .; } > RAM AT > FLASH
    __data_load = LOADADDR(.data);
    .bss (NOLOAD) : { __bss_start = .; *(.bss*) *(COMMON) . = ALIGN(4); __bss_end = .; } > RAM
    __stack_limit = ALIGN(8);
    __stack_top = ORIGIN(RAM) + LENGTH(RAM);
}
