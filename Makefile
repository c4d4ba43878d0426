# Thin wrapper: every target installs missing Debian packages, configures and builds with CMake.
BUILD_DIR ?= build
BUILD_TYPE ?= Release
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=
ifeq ($(CI),true)
  CMAKE_FLAGS += -DHANDSCAN_WERROR=ON
endif
DEMO_DIR ?= /tmp/handscan-demo

.PHONY: all deps configure build test demo bench clean format

all: build

deps:
	@./deploy/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD_DIR) -G Ninja -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) $(CMAKE_FLAGS) >/dev/null

build: configure
	@cmake --build $(BUILD_DIR) -j $(JOBS)

test: build
	@cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS) --timeout 900

demo: build
	@./deploy/demo.sh $(BUILD_DIR) $(DEMO_DIR)

bench: build
	@$(BUILD_DIR)/tests/bench/handscan_bench --benchmark_counters_tabular=true

format:
	@git ls-files '*.cpp' '*.h' | xargs clang-format -i

clean:
	@rm -rf $(BUILD_DIR)
