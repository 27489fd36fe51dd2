# screenlit — a thin wrapper around CMake, in the manner of OpenImageIO's Makefile.
#   make            install missing Debian packages, configure, build into build/, install into dist/
#   make test       the same, then run every test through ctest   (TEST=regex to select)
#   make demo       the same, then run the whole pipeline on a simulated monitor capture
#   make clean      remove build/ and dist/
# Variables: BUILD_TYPE (Release), JOBS (nproc), TEST (ctest -R regex), CMAKE_ARGS.

BUILD_TYPE ?= Release
JOBS       ?= $(shell nproc 2>/dev/null || echo 2)
BUILD_DIR  ?= build
DIST_DIR   ?= dist
DEMO_DIR   ?= demo
CMAKE_ARGS ?=

MAKEFLAGS += --no-print-directory

CCACHE := $(shell command -v ccache 2>/dev/null)
ifneq ($(CCACHE),)
  LAUNCHER := -DCMAKE_CXX_COMPILER_LAUNCHER=$(CCACHE)
endif

.PHONY: all deps configure build install test demo clean

all: install

deps:
	@bash cmake/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) \
	    -DCMAKE_INSTALL_PREFIX=$(abspath $(DIST_DIR)) $(LAUNCHER) $(CMAKE_ARGS) --log-level=WARNING

build: configure
	@cmake --build $(BUILD_DIR) -j $(JOBS)

install: build
	@cmake --install $(BUILD_DIR) > /dev/null

test: install
	@cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS) $(if $(TEST),-R $(TEST),)

demo: install
	@bash cli/demo.sh $(abspath $(DIST_DIR)) $(abspath $(DEMO_DIR))

clean:
	rm -rf $(BUILD_DIR) $(DIST_DIR)
