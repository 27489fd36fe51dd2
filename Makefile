# screenlit — a thin wrapper around CMake, in the manner of OpenImageIO's Makefile.
#   make            install missing Debian packages, configure, build into build/, install into dist/
#   make test       the same, then run every test through ctest   (TEST=regex to select)
#   make demo       the same, then run the whole pipeline on a simulated monitor capture
#   make fuzz       build the libFuzzer targets (clang, ASan+UBSan) into build-fuzz/ and run each
#                   for FUZZ_SECONDS (60) or FUZZ_RUNS iterations; crashes land in build-fuzz/crashes/
#                   (FUZZ_TARGETS to choose: rti ptm web rexr plugin lp capture config ocio plan part
#                   dome lights notes;
#                   FUZZ_SANITIZE=undefined for speed, into build-fuzz-ub/, corpus shared)
#   make fuzz-replay every corpus/seed/regression input once under ASan+UBSan
#   make asan       the whole tree with AddressSanitizer + UndefinedBehaviorSanitizer in build-asan/,
#                   then the tests of the parsers, the fit, the CLI and the plugin through ctest
#                   (ASAN_TESTS less ASAN_SKIP; any report fails the test; TEST=. for every test)
#   make tsan       the core, the plugin and the ImageCache thread test with ThreadSanitizer in build-tsan/
#   make clean      remove build/, build-asan/, build-tsan/, build-fuzz*/ and dist/
# Variables: BUILD_TYPE (Release), JOBS (nproc), TEST (ctest -R regex), CMAKE_ARGS.

BUILD_TYPE ?= Release
JOBS       ?= $(shell nproc 2>/dev/null || echo 2)
BUILD_DIR  ?= build
DIST_DIR   ?= dist
DEMO_DIR   ?= demo
CMAKE_ARGS ?=

MAKEFLAGS += --no-print-directory

# Looked up when a configure step runs, after `deps` has installed ccache (a value fixed when make
# started would configure a first, fresh build without it and the next `make` with it: a
# changed compiler launcher rebuilds every object).
LAUNCHER = $(if $(shell command -v ccache 2>/dev/null),-DCMAKE_CXX_COMPILER_LAUNCHER=$(shell command -v ccache 2>/dev/null))

ASAN_DIR     ?= build-asan
# Under ASan: every parser (core, fuzz replays, the RTI files), the fit and the CLI, the plugin in
# real OIIO programs, the thread test, the bad-input cases of shape, lights and batch. Not the
# browser, adaptive-capture, colour and fault tests, nor shape/lights/batch on good input,
# which run the same code paths again, slowly (docs/reliability.md).
ASAN_TESTS   ?= ^(core|cli|plugin|rti|fuzz|threads|shape\.errors|lights\.errors|batch\.errors)
# ...but not the two byte-equality checks of fits in many bands and tiles: 3.5 and 4.6 s here,
# 297 and 399 s under ASan (85x, not yet profiled), a fifth of the ASan
# run. Their code runs under ASan in the CLI's fits and batch.errors' tiled fit. Nor the two
# realistic domes with mounted balls (17 s each here, ray tracing the mounts' rings): the
# detection runs under ASan in the other lights tests, the rings' rendering in the simulator's.
ASAN_SKIP    ?= Fitting in many row bands|A fit in tiles is byte-equal|in mounts: the ball, not its ring
TSAN_DIR     ?= build-tsan
# Sanitized builds keep assertions (no NDEBUG) at -O2.
SAN_CMAKE    = -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE=-O2 $(LAUNCHER) --log-level=WARNING
SAN_ENV      := ASAN_OPTIONS=detect_leaks=1:halt_on_error=1:abort_on_error=0:detect_stack_use_after_return=0 \
                UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
                LSAN_OPTIONS=suppressions=$(abspath tests/sanitizers/lsan.supp):print_suppressions=0 \
                TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1:suppressions=$(abspath tests/sanitizers/tsan.supp)

# FUZZ_SANITIZE=undefined: UBSan only, ~100x faster on the .rexr/plugin targets; then
# `make fuzz-replay` runs everything the campaign found under ASan+UBSan.
FUZZ_SANITIZE ?= address,undefined
FUZZ_DIR     ?= $(if $(filter address%,$(FUZZ_SANITIZE)),build-fuzz,build-fuzz-ub)
FUZZ_DATA    := build-fuzz
FUZZ_ENV     := SCREENLIT_FUZZ_WEB_PLANES=$(abspath build-fuzz)/seeds/planes ASAN_OPTIONS=detect_leaks=1 \
                SCREENLIT_FUZZ_PLAN=$(abspath build-fuzz)/seeds/partplan \
                SCREENLIT_FUZZ_OCIO=$(abspath sample_configs/ocio-graycard)
FUZZ_SECONDS ?= 60
FUZZ_RUNS    ?=
FUZZ_TARGETS ?= rti ptm web rexr plugin lp capture config ocio plan part dome lights notes

.PHONY: all deps configure build install test demo asan tsan fuzz fuzz-replay clean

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
	@cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS) $(if $(TEST),-R '$(TEST)',)

demo: install
	@bash cli/demo.sh $(abspath $(DIST_DIR)) $(abspath $(DEMO_DIR))

asan: deps
	@cmake -S . -B $(ASAN_DIR) -DSCREENLIT_SANITIZE=address $(SAN_CMAKE)
	@cmake --build $(ASAN_DIR) -j $(JOBS)
	@cd $(ASAN_DIR) && $(SAN_ENV) ctest --output-on-failure -j $(JOBS) -R '$(if $(TEST),$(TEST),$(ASAN_TESTS))' $(if $(TEST),,-E '$(ASAN_SKIP)') 

tsan: deps
	@cmake -S . -B $(TSAN_DIR) -DSCREENLIT_SANITIZE=thread -DSCREENLIT_BUILD_TOOLS=OFF $(SAN_CMAKE)
	@cmake --build $(TSAN_DIR) -j $(JOBS) --target rexr_imageio test_threads
	@cd $(TSAN_DIR) && $(SAN_ENV) ctest --output-on-failure -R '^threads\.'

fuzz: install
	@bash cmake/install-deps.sh --fuzz
	@cmake -S . -B $(FUZZ_DIR) -DCMAKE_CXX_COMPILER=clang++ -DSCREENLIT_FUZZ=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	    -DSCREENLIT_FUZZ_SANITIZE=$(FUZZ_SANITIZE) $(LAUNCHER) --log-level=WARNING
	@cmake --build $(FUZZ_DIR) -j $(JOBS)
	@/usr/bin/python3 tests/fuzz/make_seeds.py $(FUZZ_DATA)/seeds $(abspath $(DIST_DIR))/bin/screenlit
	@mkdir -p $(FUZZ_DATA)/crashes
	@set -e; for t in $(FUZZ_TARGETS); do \
	  mkdir -p $(FUZZ_DATA)/corpus/$$t; \
	  echo "== fuzz_$$t: $(if $(FUZZ_RUNS),$(FUZZ_RUNS) runs,$(FUZZ_SECONDS) s)"; \
	  mkdir -p tests/fuzz/regressions/$$t; \
	  $(FUZZ_ENV) $(FUZZ_DIR)/tests/fuzz/fuzz_$$t $(FUZZ_DATA)/corpus/$$t $(FUZZ_DATA)/seeds/$$t tests/fuzz/regressions/$$t \
	    -artifact_prefix=$(FUZZ_DATA)/crashes/$$t- -print_final_stats=1 -max_len=65536 \
	    $(if $(FUZZ_RUNS),-runs=$(FUZZ_RUNS),-max_total_time=$(FUZZ_SECONDS)) 2>&1 | \
	    grep -E '^(stat::number_of_executed_units|stat::average_exec_per_sec|stat::peak_rss_mb|==[0-9]+==ERROR|SUMMARY)|Done' ; \
	done
	@ls $(FUZZ_DATA)/crashes | sed 's/^/crash: /'

# Every corpus, seed and regression input once, through the ASan+UBSan fuzz build.
fuzz-replay:
	@$(MAKE) fuzz FUZZ_SANITIZE=address,undefined FUZZ_RUNS=1 FUZZ_TARGETS= > /dev/null
	@set -e; for t in $(FUZZ_TARGETS); do \
	  n=$$(find $(FUZZ_DATA)/corpus/$$t $(FUZZ_DATA)/seeds/$$t tests/fuzz/regressions/$$t -type f 2>/dev/null | wc -l); \
	  echo "== fuzz_$$t: replaying $$n inputs under ASan+UBSan"; \
	  find $(FUZZ_DATA)/corpus/$$t $(FUZZ_DATA)/seeds/$$t tests/fuzz/regressions/$$t -type f 2>/dev/null | \
	    xargs -r -n 500 env $(FUZZ_ENV) build-fuzz/tests/fuzz/fuzz_$$t -rss_limit_mb=2048 2>&1 | \
	    { if grep -E '==[0-9]+==ERROR|SUMMARY|out-of-memory|timeout'; then exit 1; fi; }; \
	done

clean:
	rm -rf $(BUILD_DIR) $(ASAN_DIR) $(TSAN_DIR) build-fuzz build-fuzz-ub $(DIST_DIR)
