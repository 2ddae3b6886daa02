# hyparflow — `make demo` and `make test` work on a fresh clone of a bare Debian machine.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export VTK_DEFAULT_OPENGL_WINDOW ?= vtkEGLRenderWindow

# Debian packages that Qt (offscreen and on Xvfb) and VTK's EGL off-screen rendering need.
SYSTEM_PACKAGES := libgl1 libegl1 libgl1-mesa-dri libxkbcommon0 libfontconfig1 libglib2.0-0 libdbus-1-3 \
	xvfb xauth libxcb-cursor0 libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-render-util0 \
	libxcb-shape0 libxcb-xkb1 libxkbcommon-x11-0

.PHONY: demo test test-fast test-viewport lint bench studio pictures sysdeps venv clean

demo: sysdeps $(STAMP)
	$(VENV)/bin/hyparflow run examples/thomsen.json --out out/

test: sysdeps $(STAMP) lint
	$(PY) -m pytest -p no:xvfb --ignore=tests/viewport -q
	$(MAKE) --no-print-directory test-viewport

# the viewport tests need an X server: a virtual one (Xvfb) that outlives the test process, as a
# desktop outlives the studio (VTK closes its X connection at the process's exit)
test-viewport: sysdeps $(STAMP)
	QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1920x1200x24" $(PY) -m pytest -p no:xvfb tests/viewport -q

# ruff (rules in pyproject.toml) over the whole tree; mypy over the packages pyproject.toml lists
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

test-fast: $(STAMP)
	$(PY) -m pytest -p no:xvfb --ignore=tests/viewport -q -x -m "not slow"

bench: sysdeps $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

studio: sysdeps $(STAMP)
	$(VENV)/bin/hyparflow studio $(GRAPH)

pictures: sysdeps $(STAMP)
	$(PY) examples/render_pictures.py --out docs/pictures --width 800 --height 600
	QT_QPA_PLATFORM=offscreen $(VENV)/bin/hyparflow studio examples/thomsen.json --screenshot docs/pictures/studio.png

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip setuptools wheel
	$(PY) -m pip install --quiet -e '.[all]'
	# byte-compiled once, as installing a wheel does: a fresh process then reads the .pyc files even
	# where the environment forbids writing them (PYTHONDONTWRITEBYTECODE)
	$(PY) -m compileall -q -j 0 nodes graph_engine gui benchmarks examples
	touch $(STAMP)

# Installs the missing system packages when running as root; otherwise prints the command to run.
sysdeps:
	@missing=""; for p in $(SYSTEM_PACKAGES); do \
		dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
		if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
			echo "installing system packages:$$missing"; \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
		else \
			echo "missing system packages; run: sudo apt-get update && sudo apt-get install -y$$missing"; exit 1; \
		fi; \
	fi

clean:
	rm -rf out .pytest_cache .hypothesis build *.egg-info
