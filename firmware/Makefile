# The vgc-lab board firmware (see README.md).
#
#   make host       build/host/vgc-board (the core on Linux, simulated board, on a pty)
#                   and build/host/libvgcboard.so (the core, for ctypes: tests/firmware)
#   make rp2040     build/rp2040/vgc-board.elf: the core + ports/rp2040, Cortex-M0+
#   make teensy41   build/teensy41/vgc-board.elf and .hex: the core + ports/teensy41, Cortex-M7
#   make all        all three;  make clean
#
# The cross builds need Debian's gcc-arm-none-eabi (no vendor SDK) and print the
# image's size (arm-none-eabi-size).

BUILD := build
CORE_SRC := src/vgc_crc.c src/vgc_cobs.c src/vgc_frame.c src/vgc_receiver.c src/vgc_board.c
WARN := -std=c11 -Wall -Wextra -Werror -pedantic -Wshadow -Wstrict-prototypes \
        -Wmissing-prototypes -Wdouble-promotion -Wcast-align -Wundef
INC := -Iinclude -Isrc

# -- host -------------------------------------------------------------------------

HOST_CC ?= cc
HOST_CFLAGS ?= -O2 -g
HOST_DIR := $(BUILD)/host
HOST_CORE_OBJ := $(patsubst src/%.c,$(HOST_DIR)/core/%.o,$(CORE_SRC))
HOST_SIM_SRC := host/main.c host/sim_plant.c
HOST_SIM_OBJ := $(patsubst host/%.c,$(HOST_DIR)/sim/%.o,$(HOST_SIM_SRC))

.PHONY: all host rp2040 teensy41 clean
all: host rp2040 teensy41

host: $(HOST_DIR)/vgc-board $(HOST_DIR)/libvgcboard.so

# One set of position-independent core objects serves the program and the library.
$(HOST_DIR)/core/%.o: src/%.c Makefile
	@mkdir -p $(dir $@)
	$(HOST_CC) $(WARN) -Wconversion $(HOST_CFLAGS) -fPIC $(INC) -MMD -MP -c $< -o $@

$(HOST_DIR)/sim/%.o: host/%.c Makefile
	@mkdir -p $(dir $@)
	$(HOST_CC) $(WARN) $(HOST_CFLAGS) -D_XOPEN_SOURCE=700 $(INC) -Ihost -MMD -MP -c $< -o $@

$(HOST_DIR)/vgc-board: $(HOST_SIM_OBJ) $(HOST_CORE_OBJ)
	$(HOST_CC) $(HOST_CFLAGS) $^ -lm -o $@

$(HOST_DIR)/libvgcboard.so: $(HOST_CORE_OBJ)
	$(HOST_CC) $(HOST_CFLAGS) -shared $^ -o $@

# -- cross builds (freestanding, no vendor SDK) --------------------------------------

ARM_PREFIX ?= arm-none-eabi-
ARM_CC := $(ARM_PREFIX)gcc
ARM_SIZE := $(ARM_PREFIX)size
ARM_OBJCOPY := $(ARM_PREFIX)objcopy
ARM_CFLAGS := -Os -g -ffreestanding -ffunction-sections -fdata-sections -fno-common
ARM_LDFLAGS := -nostdlib -nostartfiles -Wl,--gc-sections
COMMON_SRC := ports/common/mini_libc.c ports/common/usb_serial.c ports/common/usb_descriptors.c \
              ports/common/usb_cdc_stub.c

RP2040_DIR := $(BUILD)/rp2040
RP2040_CPU := -mcpu=cortex-m0plus -mthumb
RP2040_SRC := $(CORE_SRC) $(COMMON_SRC) ports/rp2040/port.c ports/rp2040/startup.c
RP2040_OBJ := $(patsubst %.c,$(RP2040_DIR)/%.o,$(RP2040_SRC))

$(RP2040_DIR)/%.o: %.c Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(WARN) $(RP2040_CPU) $(ARM_CFLAGS) $(INC) -Iports/common -MMD -MP -c $< -o $@

$(RP2040_DIR)/vgc-board.elf: $(RP2040_OBJ) ports/rp2040/rp2040.ld
	$(ARM_CC) $(RP2040_CPU) $(ARM_LDFLAGS) -T ports/rp2040/rp2040.ld \
	    -Wl,-Map=$(RP2040_DIR)/vgc-board.map $(RP2040_OBJ) -lgcc -o $@

$(RP2040_DIR)/vgc-board.bin: $(RP2040_DIR)/vgc-board.elf
	$(ARM_OBJCOPY) -O binary $< $@

rp2040: $(RP2040_DIR)/vgc-board.elf $(RP2040_DIR)/vgc-board.bin
	$(ARM_SIZE) $<

TEENSY_DIR := $(BUILD)/teensy41
TEENSY_CPU := -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard
TEENSY_SRC := $(CORE_SRC) $(COMMON_SRC) ports/teensy41/port.c ports/teensy41/startup.c
TEENSY_OBJ := $(patsubst %.c,$(TEENSY_DIR)/%.o,$(TEENSY_SRC))

$(TEENSY_DIR)/%.o: %.c Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(WARN) $(TEENSY_CPU) $(ARM_CFLAGS) $(INC) -Iports/common -MMD -MP -c $< -o $@

$(TEENSY_DIR)/vgc-board.elf: $(TEENSY_OBJ) ports/teensy41/imxrt1062.ld
	$(ARM_CC) $(TEENSY_CPU) $(ARM_LDFLAGS) -T ports/teensy41/imxrt1062.ld \
	    -Wl,-Map=$(TEENSY_DIR)/vgc-board.map $(TEENSY_OBJ) -lgcc -o $@

$(TEENSY_DIR)/vgc-board.hex: $(TEENSY_DIR)/vgc-board.elf
	$(ARM_OBJCOPY) -O ihex -R .bss $< $@

teensy41: $(TEENSY_DIR)/vgc-board.elf $(TEENSY_DIR)/vgc-board.hex
	$(ARM_SIZE) $<

clean:
	rm -rf $(BUILD)

-include $(HOST_CORE_OBJ:.o=.d) $(HOST_SIM_OBJ:.o=.d) $(RP2040_OBJ:.o=.d) $(TEENSY_OBJ:.o=.d)
