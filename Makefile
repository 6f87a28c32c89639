# Two commands on a fresh machine:  make demo  (reproduce the paper)  and  make test.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
WARM   := $(VENV)/.kernels-warm
DOCS   := $(VENV)/.docs-installed

.PHONY: demo test lint bench clean browser

# The browser tests render the animation in headless Chromium (Debian packages chromium and
# chromium-driver). Installed here when missing: as root directly, otherwise with passwordless
# sudo; if neither works the browser tests skip (and fail under CI=true).
CHROMIUM := /usr/bin/chromium

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The compiled kernels, once after installing and again when a compiled source changes (≈ 30 s
# on an idle machine), so that no run pays a silent compile: numba's JIT cache, filled by a tiny
# oft bench on the JIT that calls every compiled path (single run, batch, friction, the MuJoCo
# plant's stepping loop), then the same kernels built ahead of time (runs load them without
# numba; a failed build, e.g. no C compiler, is reported and leaves runs on the JIT).
KERNEL_SOURCES := $(wildcard oft_control/simulation/kernels/*.py) oft_control/model/friction_law.py \
	oft_control/model/friction_terms.py oft_control/results/accumulators.py oft_control/results/metrics.py
$(WARM): $(STAMP) $(KERNEL_SOURCES)
	OFT_AHEAD_OF_TIME=0 $(BIN)/oft bench --robots two_link --duration 0.01 --reps 1 --batch-size 2 --batch-duration 0.01 --workers 1 --no-ivp --no-command --online-ticks 0 > /dev/null
	$(BIN)/python -m oft_control.simulation.warm
	touch $(WARM)

# make test also builds the docs site (tests/system/test_docs_site.py): the docs extra.
$(DOCS): $(STAMP) pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test,docs]'
	touch $(DOCS)

demo: $(WARM)
	$(BIN)/oft run
	@echo "make demo: done. For the README's commands, activate the venv in your shell: source $(VENV)/bin/activate"

test: $(WARM) $(DOCS) browser lint
	$(BIN)/python -m pytest -q

# ruff and mypy, configured in pyproject.toml ([tool.ruff], [tool.mypy]); fails on any finding.
lint: $(STAMP)
	$(BIN)/ruff check oft_control
	$(BIN)/mypy

browser:
	@if [ ! -x $(CHROMIUM) ]; then \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; elif sudo -n true 2>/dev/null; then SUDO="sudo -n"; \
	  else echo "make: $(CHROMIUM) is missing and installing it needs root (apt-get install chromium chromium-driver); browser tests will be skipped" >&2; exit 0; fi; \
	  $$SUDO apt-get update && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y chromium chromium-driver; \
	fi

bench: $(STAMP)
	$(BIN)/oft bench

clean:
	rm -rf $(VENV) results
