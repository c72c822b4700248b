# Builds the C ABI of the node library and this plant model against it, with pkg-config.
# `hil up` runs `make` in this directory with CARGO_TARGET_DIR set to hil's own build directory.
TARGET_DIR ?= $(or $(CARGO_TARGET_DIR),../../target)
export PKG_CONFIG_PATH := $(TARGET_DIR)/release/pkgconfig
CC ?= cc
# No fused multiply-add: the same double arithmetic, in the same order, as the built-in plant.
CFLAGS ?= -O2 -ffp-contract=off -Wall -Wextra -Werror

emps-plant: emps_plant.c libhil_node
	$(CC) $(CFLAGS) -o $@ emps_plant.c $$(pkg-config --cflags --libs hil_node) -lm

# Cargo knows when the library is up to date.
libhil_node:
	cargo build --release --quiet -p hil-node-c

.PHONY: libhil_node
