# The README's two commands: `make demo` (the main job on the bundled phantom) and `make test` (the test suite).
# Both install the Debian dependencies first (scripts/install-deps.sh, idempotent) and build with CMake + Ninja.
BUILD ?= build
ASAN_BUILD ?= build-asan-clang
TSAN_BUILD ?= build-tsan
FUZZ_BUILD ?= build-fuzz
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=

.PHONY: deps configure build demo test sanitize-test tsan-test fuzz-test robustness-test soak bench clean

deps:
	@scripts/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS) >/dev/null

build: configure
	@cmake --build $(BUILD) -j $(JOBS)

demo: build
	$(BUILD)/psmesh demo -o out/demo

test: build
	ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)

# The unit tests built by clang with -fsanitize=address,undefined (clang: half gcc's compile time under the
# sanitizers, measured on the CGAL-heavy files): every test except the end-to-end pipeline runs on the phantom
# (ctest label e2e) and the real-exam tests, which `make test` runs.
sanitize-test: deps
	@CC=clang-14 CXX=clang++-14 cmake -S . -B $(ASAN_BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Debug \
	  "-DCMAKE_CXX_FLAGS_DEBUG=-O1 -g1" -DPSMESH_SANITIZE=ON -DPSMESH_BUILD_BENCH=OFF -DPSMESH_BUILD_DATA_TESTS=OFF \
	  -DCGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE=TRUE >/dev/null
	@cmake --build $(ASAN_BUILD) -j $(JOBS)
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:suppressions=$(CURDIR)/tests/sanitizers/ubsan.supp \
	  LSAN_OPTIONS=suppressions=$(CURDIR)/tests/sanitizers/lsan.supp:print_suppressions=0 \
	  ctest --test-dir $(ASAN_BUILD) --output-on-failure -j $(JOBS) -LE e2e

# ThreadSanitizer on the parallel parts (tests/tsan/): a build of only what they need.
tsan-test: deps
	@cmake -S . -B $(TSAN_BUILD) -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPSMESH_BUILD_TSAN=ON \
	  -DPSMESH_BUILD_TESTS=OFF -DPSMESH_BUILD_BENCH=OFF -DPSMESH_BUILD_DATA_TESTS=OFF >/dev/null
	@cmake --build $(TSAN_BUILD) -j $(JOBS) --target psmesh_tsan_tests
	ctest --test-dir $(TSAN_BUILD) --output-on-failure -j $(JOBS) -L tsan

# libFuzzer targets (fuzz/, clang): a few seconds per target on its corpus, and every kept regression input.
# Longer runs: fuzz/run_fuzz.sh SECONDS.
fuzz-test: deps
	@CC=clang-14 CXX=clang++-14 cmake -S . -B $(FUZZ_BUILD) -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DPSMESH_BUILD_FUZZ=ON -DPSMESH_BUILD_TESTS=OFF -DPSMESH_BUILD_BENCH=OFF -DPSMESH_BUILD_DATA_TESTS=OFF >/dev/null
	@cmake --build $(FUZZ_BUILD) -j $(JOBS) --target psmesh_fuzz_targets
	ctest --test-dir $(FUZZ_BUILD) --output-on-failure -j $(JOBS) -L fuzz

# What CI runs after `make test`: the sanitizer builds and the fuzz targets (issue 9).
robustness-test: sanitize-test tsan-test fuzz-test

# 200 whole-pipeline runs of a small phantom in one process through the C++ API; prints the resident memory curve.
SOAK_RUNS ?= 200
soak: build
	@$(BUILD)/psmesh phantom -o out/soak/ph --size 96 80 32 --spacing 1.8 1.8 5 --progress none
	$(BUILD)/bench/bench_soak out/soak/ph/phantom.nii.gz out/soak/ph/liver_seeds.mrk.json out/soak/asset \
	  --runs $(SOAK_RUNS) --config tests/fixtures/fast_config.json --csv out/soak/rss.csv

bench: build
	$(BUILD)/bench/bench_preprocess --benchmark_counters_tabular=true
	$(BUILD)/bench/bench_laplacian --benchmark_counters_tabular=true
	$(BUILD)/bench/bench_deform --benchmark_counters_tabular=true
	$(BUILD)/bench/bench_segment_cases
	$(BUILD)/bench/bench_segment_trajectory --every 10 --set segment.iteration.convergence=p99
	$(BUILD)/bench/bench_seed_robustness
	$(BUILD)/bench/bench_assemble_stability
	$(BUILD)/bench/bench_tetrahedralize

clean:
	rm -rf $(BUILD) $(ASAN_BUILD) $(TSAN_BUILD) $(FUZZ_BUILD) out
