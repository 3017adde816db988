# Kobot-T stack: the two commands are `make demo` and `make test`.
# Both work on a fresh Debian/Ubuntu machine: they create .venv, install the project and,
# when run as root, the OS packages they need (else they print the apt command and stop).

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
KOBOT  := $(VENV)/bin/kobot
STAMP  := $(VENV)/.installed-dev
# `make demo` installs only the demo extra (a full dev install, when there is one, covers it),
# without byte-compiling every module of numpy, numba and matplotlib (7 s of CPU for 1 500
# files here): Python compiles the ones the demo imports as it imports them. Nor does pip build
# the emulated boards' extension (KOBOT_BUILD_BOARDS=0): a checkout builds them from its own
# firmware sources at first use (kobot.emulator.native), so the extension was a second build
# nothing loaded
DEMO_STAMP := $(VENV)/.installed-demo

# OS packages (ARM cross toolchain, QEMU for the Cortex-M3 test images, clang and the libFuzzer
# runtime of whatever LLVM version the distribution has, stm32flash to cross-check our bootloader
# emulation): scripts/os-deps.sh checks each by what it provides and installs what is missing
# when run as root, else prints the apt command.

.PHONY: demo test venv os-deps generate check lint python-test firmware-test firmware fuzz clean \
        help pi-bundle

help:
	@echo "make demo      - run the main job on the emulator"
	@echo "make test      - run every test (Python incl. the wheel install, firmware host + QEMU, cross builds, staleness)"
	@echo "make fuzz      - longer libFuzzer runs of the firmware register file"
	@echo "make pi-bundle - dist/pi-bundle/: the wheel, config template, systemd unit and install script for a robot"

os-deps:
	@sh scripts/os-deps.sh

# The venv. `python3 -m venv` needs ensurepip, which Debian and Ubuntu ship apart
# (python3.X-venv): it is probed first and installed when root. A .venv left half-made by an
# interrupted or failed run (no python, or a python without pip) is removed and made again.
VENV_BROKEN := $(shell [ -d $(VENV) ] && ! $(PY) -c 'import pip' >/dev/null 2>&1 && echo yes)
ifeq ($(VENV_BROKEN),yes)
.PHONY: $(PY)
endif

$(PY):
	@if [ -d $(VENV) ] && ! $(PY) -c 'import pip' >/dev/null 2>&1; then \
	  echo "$(VENV) is half-made (no working python or no pip): removing it and making it again"; \
	  rm -rf $(VENV); fi
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 10))' 2>/dev/null || { \
	  echo "kobot needs Python >= 3.10 as $(PYTHON) (make PYTHON=python3.11 ...)"; exit 1; }
	@if ! $(PYTHON) -m ensurepip --version >/dev/null 2>&1; then \
	  pkg=$$($(PYTHON) -c 'import sys; print("python%d.%d-venv" % sys.version_info[:2])'); \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "$(PYTHON) has no ensurepip (needed by python3 -m venv): installing $$pkg"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$pkg || exit 1; \
	  else echo "$(PYTHON) has no ensurepip, which python3 -m venv needs. Run: sudo apt-get install -y $$pkg"; exit 1; fi; \
	fi
	$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); echo "python3 -m venv failed; $(VENV) removed"; exit 1; }
	@# the pip ensurepip gives Python >= 3.11 (23.x) does all this needs; older ones are upgraded
	@$(PY) -c 'import pip, sys; sys.exit(int(pip.__version__.split(".")[0]) < 23)' || \
	  $(PY) -m pip install -q --upgrade pip

# A venv made before the camera extra named plain OpenCV holds opencv-contrib-python-headless,
# which owns the same cv2/ folder: it goes first, or the two overwrite each other.
$(STAMP): pyproject.toml setup.py | $(PY)
	@if $(PY) -m pip show -q opencv-contrib-python-headless >/dev/null 2>&1; then \
	  $(PY) -m pip uninstall -q -y opencv-contrib-python-headless opencv-python-headless; fi
	$(PY) -m pip install -q -e '.[dev]'
	@touch $@

venv: $(STAMP)

generate: venv
	$(KOBOT) protocol generate

check: venv
	$(KOBOT) protocol check

# ruff with the project's configuration (pyproject.toml [tool.ruff]): clean, and kept clean
lint: venv
	$(VENV)/bin/ruff check

firmware: os-deps venv
	$(MAKE) -C firmware all

firmware-test: os-deps venv
	$(MAKE) -C firmware test PYTHON=$(abspath $(PY))

python-test: venv
	$(PY) -m pytest

test: os-deps venv check lint firmware-test python-test
	@echo "make test: all suites passed"

fuzz: os-deps venv
	$(MAKE) -C firmware fuzz FUZZ_SECONDS=300

$(DEMO_STAMP): pyproject.toml setup.py | $(PY)
	@if [ -f $(STAMP) ] && [ $(STAMP) -nt pyproject.toml ] && [ $(STAMP) -nt setup.py ]; then \
	  echo "make demo: the dev install in $(VENV) has what the demo needs"; else \
	  echo "make demo: installing what the demo needs (numpy, numba, matplotlib, smbus2) into" \
	       "$(VENV) (about a minute, once)"; \
	  KOBOT_BUILD_BOARDS=0 $(PY) -m pip install -q --no-compile -e '.[demo]' || exit 1; fi
	@touch $@

demo: $(DEMO_STAMP)
	$(KOBOT) demo

# What to copy to a robot (docs/robot.md, 'Installing on the robot'): the pure wheel, built with
# KOBOT_BUILD_BOARDS=0 (no compiled emulator boards: a Pi Zero has no compiler and runs no emulator).
pi-bundle: venv
	sh scripts/pi-bundle.sh $(PY)

clean:
	$(MAKE) -C firmware clean
	rm -rf $(VENV) build dist
