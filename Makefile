# USER-RUBBLE top-level Makefile.
#   make        set up .venv (pinned wheels) and build build/rubbleplugin.so
#   make demo   set up, then run the main job on a small default scene and show its result
#   make test   set up, then run the whole test suite (C++ unit tests by ctest, then pytest)
#   make test-fast  the tests that are not marked slow (under two minutes on two cores)
#   make test-oldest  test-fast against the oldest supported LAMMPS release (LAMMPS_OLDEST)
#   make lint   clang-format (check only) on src/, ruff on python/, tests/, bench/
#   make bench  the benchmarks in their quick modes (figures printed, nothing asserted);
#               BENCH_FLAGS= (empty) runs them at full size
# LAMMPS=<wheel version> (e.g. make test LAMMPS=2024.8.29.3.0) does any of these against another
# LAMMPS stable wheel, in its own .venv-<version> and build-<version>/; the default is the wheel
# pinned in requirements.txt.
# Nothing is installed outside this directory. Running `make` again when nothing changed does
# nothing: every step is a file target with its real inputs as prerequisites.

PYTHON3 ?= python3
# The LAMMPS wheels the plugin is built and tested against (README, "LAMMPS releases"): the
# default pinned in requirements.txt, 29 Aug 2024 and, the oldest supported, 2 Aug 2023 (keep
# RUBBLE_MIN_LAMMPS_NUM in CMakeLists.txt at the same release).
LAMMPS_DEFAULT := $(shell sed -n 's/^lammps==//p' requirements.txt)
LAMMPS_OLDEST  := 2023.8.2.3.1
# only from the command line: an environment variable LAMMPS (on clusters often the path of a
# LAMMPS tree) must not switch the release
ifneq ($(origin LAMMPS),command line)
LAMMPS  := $(LAMMPS_DEFAULT)
endif
ifeq ($(LAMMPS),$(LAMMPS_DEFAULT))
VENV    := .venv
BUILD   := build
REQS    := requirements.txt
else
VENV    := .venv-$(LAMMPS)
BUILD   := build-$(LAMMPS)
# requirements.txt with only the lammps pin changed, so that every other package is the same
REQS    := $(VENV)/requirements.txt
endif
PY      := $(VENV)/bin/python
PLUGIN  := $(BUILD)/rubbleplugin.so
STAMP   := $(VENV)/.rubble-installed
SOURCES := $(wildcard src/USER-RUBBLE/*.cpp src/USER-RUBBLE/*.h tests/cpp/*.cpp) CMakeLists.txt
PYSRC   := python/pyproject.toml
JOBS    ?= 2

.PHONY: all venv plugin demo test test-fast test-oldest bench lint clean distclean format

all: $(PLUGIN)

venv: $(STAMP)

ifneq ($(REQS),requirements.txt)
$(REQS): requirements.txt
	@echo '$(LAMMPS)' | grep -Eq '^[0-9]{4}(\.[0-9]+){4}$$' || { echo "LAMMPS=$(LAMMPS): give a \
	whole lammps wheel version, e.g. 2024.8.29.3.0 (pip index versions lammps)"; exit 1; }
	@mkdir -p $(VENV)
	sed 's/^lammps==.*/lammps==$(LAMMPS)/' requirements.txt > $@
endif

$(STAMP): $(REQS) $(PYSRC)
	test -x $(PY) || $(PYTHON3) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r $(REQS)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e python
	touch $@

$(BUILD)/build.ninja: CMakeLists.txt $(STAMP)
	cmake -S . -B $(BUILD) -G Ninja -D CMAKE_BUILD_TYPE=Release -D Python3_EXECUTABLE=$(abspath $(PY))

$(PLUGIN): $(BUILD)/build.ninja $(SOURCES)
	cmake --build $(BUILD) -j $(JOBS)
	@touch $@

plugin: $(PLUGIN)

demo: $(PLUGIN)
	$(VENV)/bin/rubble demo -np $(JOBS)

test: $(PLUGIN)
	cmake --build $(BUILD) -j $(JOBS)
	cd $(BUILD) && ctest --output-on-failure
	$(PY) -m pytest -q tests

test-fast: $(PLUGIN)
	$(PY) -m pytest -q -m "not slow" tests

test-oldest:
	$(MAKE) test-fast LAMMPS=$(LAMMPS_OLDEST)

BENCH_FLAGS ?= --quick
BENCHES := pair_rubble gravity_tree gravity_refresh spinup_cost spinup_scaling error_vs_runtime \
           stability spinup_rate triaxial_rate triaxial_calibration

bench: $(PLUGIN)
	@set -e; for b in $(BENCHES); do echo "== bench/$$b.py $(BENCH_FLAGS)"; \
	  $(PY) bench/$$b.py $(BENCH_FLAGS); done

CXXFILES = $(wildcard src/USER-RUBBLE/*.cpp src/USER-RUBBLE/*.h tests/cpp/*.cpp)

lint: $(STAMP)
	$(VENV)/bin/clang-format --dry-run --Werror $(CXXFILES)
	$(VENV)/bin/ruff check python tests bench

format: $(STAMP)
	$(VENV)/bin/clang-format -i $(CXXFILES)

clean:
	rm -rf $(BUILD)

distclean: clean
	rm -rf $(VENV)
