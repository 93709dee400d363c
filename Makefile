# USER-RUBBLE top-level Makefile.
#   make        set up .venv (pinned wheels) and build build/rubbleplugin.so
#   make demo   set up, then run the main job on a small default scene and show its result
#   make test   set up, then run the whole test suite
# Nothing is installed outside this directory. Running `make` again when nothing changed does
# nothing: every step is a file target with its real inputs as prerequisites.

PYTHON3 ?= python3
VENV    := .venv
PY      := $(VENV)/bin/python
BUILD   := build
PLUGIN  := $(BUILD)/rubbleplugin.so
STAMP   := $(VENV)/.rubble-installed
SOURCES := $(wildcard src/USER-RUBBLE/*.cpp src/USER-RUBBLE/*.h) CMakeLists.txt
PYSRC   := python/pyproject.toml
JOBS    ?= 2

.PHONY: all venv plugin demo test bench clean distclean format

all: $(PLUGIN)

venv: $(STAMP)

$(STAMP): requirements.txt $(PYSRC)
	test -x $(PY) || $(PYTHON3) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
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
	$(PY) -m pytest -q tests

bench: $(PLUGIN)
	$(PY) bench/run_all.py

format:
	clang-format -i src/USER-RUBBLE/*.cpp src/USER-RUBBLE/*.h

clean:
	rm -rf $(BUILD)

distclean: clean
	rm -rf $(VENV)
