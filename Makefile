# touchdown — top-level entry points. `make demo` and `make test` work on a
# fresh Debian 12 machine: they install missing packages, configure build/,
# build, then run.
BUILD_DIR  ?= build
BUILD_TYPE ?= Release
JOBS       ?= $(shell nproc)
CMAKE_ARGS ?=

.PHONY: all deps configure build test demo bench clean

all: build

deps:
	@scripts/install-deps

$(BUILD_DIR)/CMakeCache.txt:
	cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) $(CMAKE_ARGS)

configure: deps $(BUILD_DIR)/CMakeCache.txt

build: configure
	cmake --build $(BUILD_DIR) -j$(JOBS)

test: build
	cd $(BUILD_DIR) && ctest --output-on-failure -j$(JOBS)

demo: build
	@scripts/demo $(BUILD_DIR)

# Benchmarks are built with the rest and run here, never from ctest.
bench: build
	@for b in $(BUILD_DIR)/bin/*_benchmark; do echo "== $$b"; $$b; done

clean:
	rm -rf $(BUILD_DIR)
