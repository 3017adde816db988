/* QEMU's netduino2 machine (STM32F205RF, Cortex-M3 like the F103): 1 MB flash, 128 KB RAM, at the
 * F1's addresses. For Cortex-M3 test images whose test world (sensor fakes, receiver trains)
 * does not fit next to the core in stm32vldiscovery's 8 KB; 32 KB are used here. The firmware's
 * own budget is the cross build's size check (FLASH_BUDGET / RAM_BUDGET), not this. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 256K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 32K
}
INCLUDE stm32f1_sections.ld
