# Offline firmware build with Debian's gcc-avr, avr-libc and arduino-core-avr, using the flags
# PlatformIO's atmelavr platform would use, so `pio run` online and `make` offline agree.
#
#   make                      build/uno/firmware.elf + .hex  (BOARD=uno|nano|mega2560)
#   make BAUD=500000          build/uno-b500000/             (a baud with a [[baud_rates]] entry)
#   make UNLOCK_RATE=1        build/uno-unlocked/            (SET_RATE up to 10 kHz, benchmarks only)
#   make size-check           fails when flash or static RAM exceed the board's limits
#   make host                 build/host/sg_harness          (ASan/UBSan host harness)
#   make sim                  firmware/sim (its own Makefile)
#   make clean

BOARD ?= uno
BAUD ?=
UNLOCK_RATE ?=
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr

ifeq ($(BOARD),uno)
  MCU := atmega328p
  BOARD_DEFINE := ARDUINO_AVR_UNO
  VARIANT := standard
  FLASH_LIMIT := 32256   # 32 KiB less the 512-byte Optiboot
  RAM_SIZE := 2048
else ifeq ($(BOARD),nano)
  MCU := atmega328p
  BOARD_DEFINE := ARDUINO_AVR_NANO
  VARIANT := eightanaloginputs
  FLASH_LIMIT := 30720   # the Nano's old 2 KiB bootloader
  RAM_SIZE := 2048
else ifeq ($(BOARD),mega2560)
  MCU := atmega2560
  BOARD_DEFINE := ARDUINO_AVR_MEGA2560
  VARIANT := mega
  FLASH_LIMIT := 253952  # 256 KiB less the 8 KiB stk500v2 bootloader
  RAM_SIZE := 8192
else
  $(error BOARD must be uno, nano or mega2560)
endif
STACK_MARGIN := 512
RAM_LIMIT := $(shell echo $$(($(RAM_SIZE) - $(STACK_MARGIN))))

VARIANT_NAME := $(BOARD)$(if $(BAUD),-b$(BAUD))$(if $(UNLOCK_RATE),-unlocked)
BUILD := build/$(VARIANT_NAME)
HOST_BUILD := build/host

CC := avr-gcc
CXX := avr-g++
AR := avr-gcc-ar
OBJCOPY := avr-objcopy
SIZE := avr-size

DEFINES := -DF_CPU=16000000UL -DARDUINO=10819 -D$(BOARD_DEFINE) -DARDUINO_ARCH_AVR
DEFINES += $(if $(BAUD),-DSG_BAUD=$(BAUD)ul)
DEFINES += $(if $(UNLOCK_RATE),-DSG_UNLOCK_RATE)
COMMON := -mmcu=$(MCU) $(DEFINES) -Os -g -ffunction-sections -fdata-sections -flto \
          -I$(ARDUINO_DIR)/cores/arduino -I$(ARDUINO_DIR)/variants/$(VARIANT) -Icore
CFLAGS := $(COMMON) -std=gnu11
CXXFLAGS := $(COMMON) -std=gnu++17 -fno-exceptions -fno-threadsafe-statics -fno-rtti
WARN := -Wall -Wextra -Werror
LDFLAGS := -mmcu=$(MCU) -Os -flto -fuse-linker-plugin -Wl,--gc-sections

# Only the core pieces the glue uses (init, millis, main); HardwareSerial stays out because
# this firmware owns the USART vectors.
CORE_SOURCES := main.cpp wiring.c hooks.c abi.cpp new.cpp
CORE_OBJECTS := $(addprefix $(BUILD)/arduino/,$(addsuffix .o,$(CORE_SOURCES)))
FW_SOURCES := $(wildcard core/*.cpp) $(wildcard src/*.cpp)
FW_OBJECTS := $(addprefix $(BUILD)/,$(FW_SOURCES:.cpp=.o))
HEADERS := $(wildcard core/*.h) $(wildcard src/*.h)

.PHONY: all size size-check host sim clean
all: $(BUILD)/firmware.elf $(BUILD)/firmware.hex

$(BUILD)/arduino/%.c.o: $(ARDUINO_DIR)/cores/arduino/%.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/arduino/%.cpp.o: $(ARDUINO_DIR)/cores/arduino/%.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@
$(BUILD)/arduino/core.a: $(CORE_OBJECTS)
	rm -f $@
	$(AR) rcs $@ $^

$(BUILD)/%.o: %.cpp $(HEADERS) Makefile
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $(WARN) -c $< -o $@

$(BUILD)/firmware.elf: $(FW_OBJECTS) $(BUILD)/arduino/core.a
	$(CC) $(LDFLAGS) $(FW_OBJECTS) $(BUILD)/arduino/core.a -lm -o $@
$(BUILD)/firmware.hex: $(BUILD)/firmware.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

size: $(BUILD)/firmware.elf
	$(SIZE) -A $<

# flash = .text + .data (the initialisers live in flash); RAM = .data + .bss.
size-check: $(BUILD)/firmware.elf
	@$(SIZE) -A $< | awk -v flash_limit=$(FLASH_LIMIT) -v ram_limit=$(RAM_LIMIT) -v name=$(VARIANT_NAME) ' \
	  $$1 == ".text" { text = $$2 } $$1 == ".data" { data = $$2 } $$1 == ".bss" { bss = $$2 } \
	  END { flash = text + data; ram = data + bss; \
	        printf "%s: flash=%d/%d ram=%d/%d (data=%d bss=%d)\n", name, flash, flash_limit, ram, ram_limit, data, bss; \
	        if (flash > flash_limit) { print "size-check: flash over the limit"; exit 1 } \
	        if (ram > ram_limit) { print "size-check: static RAM leaves less than the stack margin"; exit 1 } }'

# -ffp-contract=off: no FMA, so float results match the ATmega's separate multiply and add.
HOST_CXXFLAGS := -std=c++17 -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all \
                 -ffp-contract=off -Wall -Wextra -Werror -Icore
# The harness: the portable core plus test/ (the harness and its encoder for arbitrary frames).
HOST_SOURCES := $(wildcard core/*.cpp) $(wildcard test/*.cpp)
host: $(HOST_BUILD)/sg_harness
$(HOST_BUILD)/sg_harness: $(HOST_SOURCES) $(wildcard core/*.h) $(wildcard test/*.h) Makefile
	@mkdir -p $(dir $@)
	g++ $(HOST_CXXFLAGS) -Itest $(HOST_SOURCES) -o $@

sim:
	$(MAKE) -C sim

clean:
	rm -rf build
