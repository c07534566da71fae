/* Teensy 4.1 (i.MX RT1062): code executes in place from the 8 MB QSPI flash at
 * 0x60000000 (boot header first: FlexSPI config at 0, IVT and boot data at 0x1000);
 * data, bss and stack in OCRAM2 (512 KB at 0x20200000, on at reset: no FlexRAM set-up
 * needed). Slower than running from ITCM/DTCM, and plenty for this loop. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x60000000, LENGTH = 8M
    RAM   (rwx) : ORIGIN = 0x20200000, LENGTH = 512K
}

ENTRY(reset_handler)

SECTIONS
{
    .text :
    {
        KEEP(*(.flashconfig))
        . = 0x1000;
        KEEP(*(.ivt))
        . = 0x1020;
        KEEP(*(.bootdata))
        . = 0x2000;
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
    __flash_image_length = __data_load + SIZEOF(.data) - ORIGIN(FLASH);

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
