# Thin wrapper: every target installs missing Debian packages, configures and builds with CMake.
BUILD_DIR ?= build
BUILD_TYPE ?= Release
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=
ifeq ($(CI),true)
  CMAKE_FLAGS += -DHANDSCAN_WERROR=ON
endif
DEMO_DIR ?= /tmp/handscan-demo
CRASH_LOOPS ?= 100

TSAN_DIR ?= build-tsan
TSAN_TESTS = tests/unit/daemon/daemon_test tests/integration/capture_test tests/unit/store/store_test

ASAN_DIR ?= build-asan

FUZZ_DIR ?= build-fuzz
FUZZ_WORK ?= $(FUZZ_DIR)/fuzz-work
FUZZ_SECONDS ?= 600
FUZZ_PARALLEL ?= 1
FUZZ_TARGETS = fuzz_daemon_config fuzz_rig_yaml fuzz_hand_yaml fuzz_board_spec fuzz_record_header \
  fuzz_commit_log fuzz_session_folder fuzz_ply fuzz_npy fuzz_c3d fuzz_rpc

.PHONY: all deps configure build test check crash-loop soak tsan tsan-deps tsan-build asan fuzz demo bench clean format

all: build

deps:
	@./deploy/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD_DIR) -G Ninja -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) $(CMAKE_FLAGS) >/dev/null

build: configure
	@cmake --build $(BUILD_DIR) -j $(JOBS)

# The serial tests first, as soon as their programs are built, with the rest of the suite
# compiling beside them at idle priority; then the others (tests/support/run_suite.sh).
# TEST_IDLE is a command to run at idle priority once the suite is built (.ci/run's TSan build).
TEST_IDLE ?=
test: configure
	@./tests/support/run_suite.sh $(BUILD_DIR) $(JOBS) '$(TEST_IDLE)'

# A developer's inner loop: the unit tier (tests/CMakeLists.txt: no clip rendered, no server),
# about a minute. `ctest -L integration` and `ctest -L slow` are the other two tiers.
check: build
	@cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS) -L unit

# The crash loop (issue 24, tests/integration/crash_loop_test.cpp): handscand on the sim rig
# killed with SIGKILL at a random moment and restarted CRASH_LOOPS times, each recovered session
# checked; ends with one line of figures. HANDSCAN_CRASH_SEED=S replays a run's kill moments.
# About 5 s a kill (7.5 min for 100 on 2 cores); ctest runs the same test with 3.
crash-loop: build
	@HANDSCAN_CRASH_LOOPS=$(CRASH_LOOPS) $(BUILD_DIR)/tests/integration/crash_loop_test \
	  --gtest_filter=CrashLoopTest.*:-CrashLoopTest.Inputs

# The soak (issue 24, tests/load/soak.py): 39 sim cameras recording at 30 Hz for SOAK_MINUTES
# with two web viewers and a results watcher, cyclictest beside it as a probe of the machine;
# samples, a plot and a verdict in SOAK_OUT.
SOAK_MINUTES ?= 30
SOAK_OUT ?= /tmp/handscan-soak
soak: build
	@./deploy/install-deps.sh --soak
	@./tests/load/soak.py --build $(BUILD_DIR) --minutes $(SOAK_MINUTES) --out $(SOAK_OUT)

# The pipeline tests under ThreadSanitizer (clang: the lock-free rings annotate themselves for
# it; Debian's uninstrumented libtbb is suppressed). Any report fails the run. The same clang
# build checks the locking rules of the daemon, the service and the store (-Wthread-safety,
# core/mutex.h): handscan_service and handscan_web are built for that.
# `make tsan-build` builds them only (.ci/run builds them while the Release tests run).
tsan-deps:
	@./deploy/install-deps.sh --tsan

tsan-build: tsan-deps
	@CC=clang CXX=clang++ cmake -S . -B $(TSAN_DIR) -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DHANDSCAN_SANITIZE=thread $(CMAKE_FLAGS) >/dev/null
	@cmake --build $(TSAN_DIR) -j $(JOBS) --target daemon_test capture_test store_test handscan_service handscan_web

tsan: tsan-build
	@for t in $(TSAN_TESTS); do \
	  echo "tsan: $$t"; \
	  TSAN_OPTIONS="suppressions=$(CURDIR)/tests/tsan.supp exitcode=66 $(TSAN_OPTIONS)" \
	    $(TSAN_DIR)/$$t --gtest_brief=1 || exit 1; \
	done

# The whole suite under AddressSanitizer and UndefinedBehaviorSanitizer (clang); a UBSan report
# fails its test (-fno-sanitize-recover, set by the CMake option).
asan:
	@./deploy/install-deps.sh --asan
	@CC=clang CXX=clang++ cmake -S . -B $(ASAN_DIR) -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DHANDSCAN_SANITIZE=address,undefined $(CMAKE_FLAGS) >/dev/null
	@cmake --build $(ASAN_DIR) -j $(JOBS)
	@cd $(ASAN_DIR) && ASAN_OPTIONS="detect_leaks=1:abort_on_error=1 $(ASAN_OPTIONS)" \
	  LSAN_OPTIONS="suppressions=$(CURDIR)/tests/lsan.supp $(LSAN_OPTIONS)" \
	  UBSAN_OPTIONS="print_stacktrace=1 $(UBSAN_OPTIONS)" \
	  ctest --output-on-failure -j $(JOBS) --timeout 1800

# libFuzzer on every parser of outside input (tests/fuzz/README.md): FUZZ_SECONDS each,
# FUZZ_PARALLEL at a time; fails when any target found an input (kept in $(FUZZ_WORK)).
fuzz:
	@./deploy/install-deps.sh --fuzz
	@CC=clang CXX=clang++ cmake -S . -B $(FUZZ_DIR) -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DHANDSCAN_FUZZ=ON -DHANDSCAN_BUILD_TESTS=OFF $(CMAKE_FLAGS) >/dev/null
	@cmake --build $(FUZZ_DIR) -j $(JOBS) --target $(FUZZ_TARGETS)
	@./tests/fuzz/run_fuzzers.sh $(abspath $(FUZZ_DIR)) $(abspath $(FUZZ_WORK)) $(FUZZ_SECONDS) \
	  $(FUZZ_PARALLEL) $(FUZZ_TARGETS)

demo: build
	@./deploy/demo.sh $(BUILD_DIR) $(DEMO_DIR)

# The analysis benchmark compares with Open3D and CGAL (installed here, found at configure time).
bench: build
	@./deploy/install-deps.sh --bench
	@cmake -S . -B $(BUILD_DIR) >/dev/null && cmake --build $(BUILD_DIR) -j $(JOBS)
	@$(BUILD_DIR)/tests/bench/handscan_bench --benchmark_counters_tabular=true
	@$(BUILD_DIR)/tests/bench/handscan_analysis_bench --benchmark_counters_tabular=true

format:
	@git ls-files '*.cpp' '*.h' | xargs clang-format -i

clean:
	@rm -rf $(BUILD_DIR)
