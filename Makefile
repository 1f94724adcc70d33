# Both targets set up their own virtual environment (.venv) and install the package on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test browser lint bench mutate clean

# the install goes through uv (from PyPI, into the venv): 13 s on a fresh 2-core machine against pip's 74 s, the same
# resolved versions; plain pip where uv cannot be installed or fails
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	( $(PY) -m pip install --quiet uv && $(VENV)/bin/uv pip install --quiet --python $(PY) -e ".[test,crosscheck]" ) \
		|| ( $(PY) -m pip install --quiet --upgrade pip && $(PY) -m pip install --quiet -e ".[test,crosscheck]" )
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/scaralab reproduce --out reproduction

# the suite's time is mostly numba compiling its loop variants, single-threaded: one pytest worker per core (whole
# test files each, so a file's fixtures are built once, or the files of a group that share a costly session fixture:
# --dist loadgroup with tests/conftest.py's marks) compiles on every core at once; the units in collection order
# (--no-loadscope-reorder), which tests/conftest.py starts with the longest
test: $(STAMP) browser
	$(VENV)/bin/ruff check src tests benchmarks examples tools
	$(PY) -m pytest -q -n auto --dist loadgroup --no-loadscope-reorder

# the studio's browser tests (tests/test_studio_browser.py) drive the system's Chromium through Playwright's Python
# client (never a browser Playwright downloads): installed from the system's package manager where it is missing, as
# on a clean CI machine (root, or sudo)
CHROMIUM ?= $(shell command -v chromium 2>/dev/null || echo /usr/bin/chromium)
browser:
	@[ -x "$(CHROMIUM)" ] || { echo "installing chromium (apt-get) for the studio's browser tests"; \
		SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
		$$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium >/dev/null; }

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks examples tools
	$(VENV)/bin/ruff format --check src tests benchmarks examples tools

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

# mutation testing, on demand only (never part of `test`; docs/testing.md): a git snapshot of the revision, one
# mutant at a time with a fresh numba cache; results appended to benchmarks/results/mutation.{json,md}, so an
# interrupted run continues where it stopped. E.g. make mutate MUTATE_ARGS="--only speed-integrator-removed"
MUTATE_ARGS ?= --rev HEAD --sample 20 --seed 1 --workers 1 --resume
mutate: $(STAMP)
	nice -n 10 $(PY) tools/mutate.py $(MUTATE_ARGS)

clean:
	rm -rf $(VENV) .pytest_cache
	find src -name "*.nbi" -delete -o -name "*.nbc" -delete
