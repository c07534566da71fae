/* RP2040, code in flash (XIP at 0x10000000), data and stack in SRAM.
 *
 * The first 256 bytes of flash are the second-stage bootloader (boot2) that the boot
 * ROM copies to SRAM, checks (CRC32) and runs to set up the QSPI flash for execute in
 * place; it then starts the vector table at 0x10000100. boot2 is flash-chip specific
 * and comes with pico-sdk (src/rp2_common/boot_stage2, e.g. boot2_w25q080 for the
 * Pico's W25Q16). It is not in this repository (no SDK here): the .boot2 section is
 * empty, so this image LINKS but DOES NOT BOOT until a boot2 is linked in (see
 * firmware/README.md). */
MEMORY
{
    BOOT2 (rx)  : ORIGIN = 0x10000000, LENGTH = 256
    FLASH (rx)  : ORIGIN = 0x10000100, LENGTH = 2048K - 256
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 256K
}

ENTRY(reset_handler)

SECTIONS
{
    .boot2 : { KEEP(*(.boot2)) } > BOOT2

    .text :
    {
        KEEP(*(.vectors))
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
    } > FLASH

    .data :
    {
        __data_start = .;
        *(.data*)
        . = ALIGN(4);
        __data_end = .;
    } > RAM AT > FLASH
    __data_load = LOADADDR(.data);

    .bss (NOLOAD) :
    {
        __bss_start = .;
        *(.bss*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > RAM

    __stack_top = ORIGIN(RAM) + LENGTH(RAM);

    /DISCARD/ : { *(.ARM.exidx*) *(.comment) }
}
