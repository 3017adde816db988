# Range-and-bearing board firmware: cross build, host tests, QEMU Cortex-M3 tests, libFuzzer.
#
#   make            build/rnb.elf, .bin, .hex (arm-none-eabi-gcc), prints the size and checks
#                   the budget (24 KB flash, 8 KB static RAM)
#   make test       the firmware, the core's host tests (ASan + UBSan, conformance vectors
#                   included), the host library for the Python tests, the same core tests on a
#                   Cortex-M3 under QEMU and a short libFuzzer run
#   make fuzz       a longer libFuzzer run (FUZZ_SECONDS, default 300)
#   make cycles     instruction counts of the scan update and a config write's STOP (QEMU icount)
#   make host       build/host/librnb_host.so (ctypes: test/test_rnb_firmware_host.py)
#   make print-sources   the firmware's source list (the PlatformIO sync test reads it)

NAME := rnb
COMMON := ../common
GEN := $(COMMON)/generated
QEMU_TIMEOUT ?= 120

# ---- sources: the one list, shared with platformio.ini (checked by test/test_rnb_firmware_build.py)
COMMON_SRCS := $(COMMON)/stm32f1_startup.c $(COMMON)/stm32f1_system.c $(COMMON)/stm32f1_i2c_slave.c \
               $(COMMON)/stm32f1_i2c_recover.c \
               $(COMMON)/kobot_regfile.c $(COMMON)/kobot_crc.c $(GEN)/rnb_map.c
CORE_SRCS := core/vl6180x.c core/rnb_tof.c core/rnb_ir.c core/rnb_irdata.c core/rnb_link.c core/rnb_sectors.c \
             core/rnb_app.c
BOARD_SRCS := board/main.c board/board.c board/i2c_master.c board/ir_io.c
FIRMWARE_SRCS := $(COMMON_SRCS) $(CORE_SRCS) $(BOARD_SRCS)
LDSCRIPT := $(COMMON)/stm32f103c8.ld
INCLUDES := -I$(COMMON) -I$(GEN) -Icore -Iboard

.PHONY: all host test host-test qemu-test fuzz fuzz-short cycles

all: firmware

include $(COMMON)/kobot_board.mk

$(BUILD)/$(NAME).elf: $(wildcard core/*.h board/*.h)

# the vector generator needs the kobot package: PYTHON when it has it, else the project's venv
VENV_PYTHON := $(abspath ../../.venv/bin/python)
KOBOT_PYTHON := $(shell $(PYTHON) -c 'import kobot.protocol' >/dev/null 2>&1 && echo $(PYTHON) || echo $(VENV_PYTHON))

# the portable part: the core and the register file, for the host and QEMU test builds
PORTABLE_SRCS := $(CORE_SRCS) $(COMMON)/kobot_regfile.c $(COMMON)/kobot_crc.c $(GEN)/rnb_map.c
VECTORS_C := $(BUILD)/gen/rnb_vectors.c
TEST_SRCS := test/rnb_check.c test/test_vl6180x.c test/test_tof.c test/test_ir.c test/test_irdata.c \
             test/test_sectors.c test/test_app.c test/test_legacy.c test/test_vectors.c host/fake_vl6180x.c \
             host/ir_trains.c host/rnb_sim.c $(VECTORS_C)
TEST_HEADERS := $(wildcard core/*.h test/*.h host/*.h $(COMMON)/*.h $(GEN)/*.h)
TEST_INCLUDES := $(INCLUDES) -Itest -Ihost

# The conformance vectors as a C array, lowered from protocol/vectors/ at build time.
$(VECTORS_C): $(wildcard ../../protocol/vectors/*/*.json) ../../protocol/vectors.py ../../protocol/rnb.toml
	@mkdir -p $(@D)
	$(KOBOT_PYTHON) -c 'import sys; from kobot.protocol.vectors import to_c_source; sys.stdout.write(to_c_source("rnb"))' > $@.tmp
	mv $@.tmp $@

# ---- host: the core tests, and the core with its simulated world as a shared library
HOST_TEST := $(BUILD)/host/test_rnb_core
$(HOST_TEST): $(PORTABLE_SRCS) $(TEST_SRCS) test/main_host.c $(TEST_HEADERS)
	@mkdir -p $(@D)
	$(HOST_CC) $(CFLAGS_HOST) $(TEST_INCLUDES) $(PORTABLE_SRCS) $(TEST_SRCS) test/main_host.c -o $@

host: $(BUILD)/host/librnb_host.so

HOST_LIB_SRCS := host/rnb_host.c host/rnb_sim.c host/fake_vl6180x.c host/ir_trains.c
$(BUILD)/host/librnb_host.so: $(PORTABLE_SRCS) $(HOST_LIB_SRCS) $(TEST_HEADERS)
	@mkdir -p $(@D)
	$(HOST_CC) -std=c11 -O1 -g $(WARN) $(TEST_INCLUDES) -fPIC -shared \
	  $(PORTABLE_SRCS) $(HOST_LIB_SRCS) -o $@

# ---- host: the board layer (board/*.c unchanged) against plain-struct peripherals and a
# model of the bus and timers (test/fake_periph.c, test/test_board_*.c)
BOARD_TEST_FLAGS := $(CFLAGS_HOST) -DKOBOT_FAKE_PERIPHERALS -DRNB_BOARD_TEST $(TEST_INCLUDES)
BOARD_TEST_COMMON := test/fake_periph.c test/rnb_check.c
$(BUILD)/host/test_board_ir: test/test_board_ir.c board/ir_io.c core/rnb_ir.c core/rnb_irdata.c $(BOARD_TEST_COMMON) \
                             $(TEST_HEADERS) $(wildcard board/*.h)
	@mkdir -p $(@D)
	$(HOST_CC) $(BOARD_TEST_FLAGS) test/test_board_ir.c board/ir_io.c core/rnb_ir.c core/rnb_irdata.c ../common/kobot_crc.c \
	  $(BOARD_TEST_COMMON) -o $@
$(BUILD)/host/test_board_i2c: test/test_board_i2c.c board/i2c_master.c board/board.c \
                              $(COMMON)/stm32f1_i2c_recover.c \
                              $(BOARD_TEST_COMMON) $(TEST_HEADERS) $(wildcard board/*.h)
	@mkdir -p $(@D)
	$(HOST_CC) $(BOARD_TEST_FLAGS) test/test_board_i2c.c board/i2c_master.c board/board.c \
	  $(COMMON)/stm32f1_i2c_recover.c \
	  $(BOARD_TEST_COMMON) -o $@
BOARD_TESTS := $(BUILD)/host/test_board_ir $(BUILD)/host/test_board_i2c

host-test: $(HOST_TEST) host $(BOARD_TESTS)
	./$(HOST_TEST)
	./$(BUILD)/host/test_board_ir
	./$(BUILD)/host/test_board_i2c

# ---- QEMU: the same tests as a Cortex-M3 image. netduino2 (STM32F205, a Cortex-M3 at the F1's
# addresses), because the test world (eight sensor fakes, eight receivers' trains) and the core
# with its 254-byte map no longer fit stm32vldiscovery's 8 KB; the firmware's RAM budget is the
# cross build's check above.
QEMU_MACHINE := netduino2
QEMU_LD := $(COMMON)/stm32f205_qemu.ld
QEMU_ELF := $(BUILD)/qemu/test_rnb_qemu.elf
QEMU_SRCS := $(COMMON)/stm32f1_startup.c test/main_qemu.c $(PORTABLE_SRCS) $(TEST_SRCS)
$(QEMU_ELF): $(QEMU_SRCS) $(TEST_HEADERS) $(QEMU_LD) Makefile
	@mkdir -p $(@D)
	$(CC_ARM) $(CFLAGS_ARM) $(TEST_INCLUDES) -O2 $(LDFLAGS_ARM) -T$(QEMU_LD) \
	  -Wl,-Map=$(BUILD)/qemu/test_rnb_qemu.map $(QEMU_SRCS) $(LDLIBS_ARM) -o $@

qemu-test: $(QEMU_ELF)
	$(QEMU_RUN) -kernel $(QEMU_ELF)

# Instruction counts of the scan update and of a config write's STOP (QEMU icount, as the LLC)
cycles: $(QEMU_ELF)
	$(QEMU_RUN) -icount shift=0 -kernel $(QEMU_ELF) -append cycles

# ---- libFuzzer over the core's inputs: receiver edges and bus transactions
FUZZER := $(BUILD)/fuzz/fuzz_rnb
$(FUZZER): test/fuzz_rnb.c $(PORTABLE_SRCS) $(TEST_HEADERS)
	@mkdir -p $(@D) $(BUILD)/fuzz/corpus
	$(CLANG) $(CFLAGS_FUZZ) $(INCLUDES) test/fuzz_rnb.c $(PORTABLE_SRCS) -o $@

# and over the IR data frame decoder alone: round trips and arbitrary edges (test/fuzz_irdata.c)
FUZZER_IRD := $(BUILD)/fuzz/fuzz_irdata
$(FUZZER_IRD): test/fuzz_irdata.c core/rnb_irdata.c $(COMMON)/kobot_crc.c $(TEST_HEADERS)
	@mkdir -p $(@D) $(BUILD)/fuzz/corpus_irdata
	$(CLANG) $(CFLAGS_FUZZ) $(INCLUDES) test/fuzz_irdata.c core/rnb_irdata.c $(COMMON)/kobot_crc.c -o $@

fuzz-short: $(FUZZER) $(FUZZER_IRD)
	./$(FUZZER) -max_total_time=$(FUZZ_SHORT_SECONDS) -seed=1 -max_len=512 $(BUILD)/fuzz/corpus
	./$(FUZZER_IRD) -max_total_time=$(FUZZ_SHORT_SECONDS) -seed=1 -max_len=512 $(BUILD)/fuzz/corpus_irdata

fuzz: $(FUZZER) $(FUZZER_IRD)
	./$(FUZZER) -max_total_time=$(FUZZ_SECONDS) -max_len=512 $(BUILD)/fuzz/corpus
	./$(FUZZER_IRD) -max_total_time=$(FUZZ_SECONDS) -max_len=512 $(BUILD)/fuzz/corpus_irdata

test: firmware host-test qemu-test fuzz-short
