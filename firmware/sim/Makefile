# Builds the simavr runner and its probe firmware into firmware/build/sim/.
#
#   make -C firmware/sim          runner (sg_simavr) and probe.elf
#   make -C firmware/sim clean
#
# Debian's simavr 1.6: `pkg-config --libs simavr` fails (it wants libelf-dev), so the flags
# are spelled out. libsimavr links libelf itself.

SIM_DIR   := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
BUILD_DIR := $(abspath $(SIM_DIR)/../build/sim)

CC       ?= cc
CFLAGS   ?= -O2 -g
CFLAGS   += -std=gnu11 -Wall -Wextra -Wno-unused-parameter -I/usr/include/simavr
LDLIBS   += -lsimavr -lsimavrparts -lm

AVR_CC     ?= avr-gcc
AVR_MCU    ?= atmega328p
AVR_F_CPU  ?= 16000000UL
AVR_CFLAGS ?= -Os -g -std=gnu11 -Wall -Wextra -mmcu=$(AVR_MCU) -DF_CPU=$(AVR_F_CPU)

RUNNER := $(BUILD_DIR)/sg_simavr
PROBE  := $(BUILD_DIR)/probe.elf

.PHONY: all runner probe clean
all: runner probe
runner: $(RUNNER)
probe: $(PROBE)

$(BUILD_DIR):
	mkdir -p $@

$(RUNNER): $(SIM_DIR)/sg_simavr.c $(SIM_DIR)/Makefile | $(BUILD_DIR)
	$(CC) $(CFLAGS) -o $@ $< $(LDFLAGS) $(LDLIBS)

$(PROBE): $(SIM_DIR)/test/probe.c $(SIM_DIR)/Makefile | $(BUILD_DIR)
	$(AVR_CC) $(AVR_CFLAGS) -o $@ $<

clean:
	rm -f $(RUNNER) $(PROBE)
