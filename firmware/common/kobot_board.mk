# Make rules every Kobot STM32F1 board shares. A board Makefile sets NAME, FIRMWARE_SRCS,
# LDSCRIPT and INCLUDES (and may set FLASH_BUDGET / RAM_BUDGET), then includes this file:
#
#   include ../common/kobot_board.mk
#
# It provides the toolchain and flags, the firmware image rules ($(BUILD)/$(NAME).elf, .bin,
# .hex), the `firmware` target that prints the size and fails over budget, `print-sources` (read
# by the PlatformIO sync tests), `clean`, and QEMU_RUN for Cortex-M3 test images.

# the project's venv when there is one (lowering the vectors needs the kobot package)
PYTHON ?= $(if $(wildcard ../../.venv/bin/python),$(abspath ../../.venv/bin/python),python3)
FUZZ_SECONDS ?= 300
FUZZ_SHORT_SECONDS ?= 10
QEMU_TIMEOUT ?= 60
BUILD ?= build
COMMON ?= ../common
GEN ?= $(COMMON)/generated
FLASH_BUDGET ?= 24576
RAM_BUDGET ?= 8192

WARN := -Wall -Wextra -Werror -Wshadow -Wdouble-promotion -Wundef
CROSS := arm-none-eabi-
CC_ARM := $(CROSS)gcc
OBJCOPY := $(CROSS)objcopy
SIZE := $(CROSS)size
ARCH := -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
CFLAGS_ARM := -std=c11 $(ARCH) -Os -g3 $(WARN) -ffunction-sections -fdata-sections -fno-common
LDFLAGS_ARM := $(ARCH) -nostartfiles --specs=nano.specs -Wl,--gc-sections -L$(COMMON) \
               -Wl,--no-warn-rwx-segments
LDLIBS_ARM := -lm

HOST_CC ?= gcc
CFLAGS_HOST := -std=c11 -O1 -g $(WARN) -fsanitize=address,undefined -fno-sanitize-recover=all
CLANG ?= clang
CFLAGS_FUZZ := -std=c11 -O1 -g $(WARN) -fsanitize=fuzzer,address,undefined \
               -fno-sanitize-recover=all

QEMU_MACHINE ?= stm32vldiscovery
QEMU_RUN = timeout $(QEMU_TIMEOUT) qemu-system-arm -M $(QEMU_MACHINE) -nographic -monitor none \
           -serial null -semihosting-config enable=on,target=native

.PHONY: firmware print-sources clean

firmware: $(BUILD)/$(NAME).bin $(BUILD)/$(NAME).hex
	@$(SIZE) $(BUILD)/$(NAME).elf
	@$(SIZE) -A $(BUILD)/$(NAME).elf | awk -v fb=$(FLASH_BUDGET) -v rb=$(RAM_BUDGET) ' \
	  $$1==".isr_vector"||$$1==".text"||$$1==".ARM.exidx" {flash+=$$2} \
	  $$1==".data" {flash+=$$2; ram+=$$2} $$1==".bss"||$$1==".noinit" {ram+=$$2} \
	  END { printf "flash %d / %d bytes, static RAM %d / %d bytes\n", flash, fb, ram, rb; \
	        if (flash > fb || ram > rb) { print "over budget"; exit 1 } }'

$(BUILD)/$(NAME).elf: $(FIRMWARE_SRCS) $(wildcard $(COMMON)/*.h $(GEN)/*.h) $(LDSCRIPT) \
                      $(COMMON)/stm32f1_sections.ld Makefile $(COMMON)/kobot_board.mk
	@mkdir -p $(BUILD)
	$(CC_ARM) $(CFLAGS_ARM) $(INCLUDES) $(LDFLAGS_ARM) -T$(LDSCRIPT) \
	  -Wl,-Map=$(BUILD)/$(NAME).map $(FIRMWARE_SRCS) $(LDLIBS_ARM) -o $@

$(BUILD)/$(NAME).bin: $(BUILD)/$(NAME).elf
	$(OBJCOPY) -O binary $< $@

$(BUILD)/$(NAME).hex: $(BUILD)/$(NAME).elf
	$(OBJCOPY) -O ihex $< $@

print-sources:
	@echo $(FIRMWARE_SRCS)
	@echo LDSCRIPT $(LDSCRIPT)

clean:
	rm -rf $(BUILD)
