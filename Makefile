# Two commands for a fresh machine: `make demo` and `make test`.
# Both create .venv when absent and install the project into it first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test test-slow bench lint clean browser

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cobra-twin demo

# The report tests open report.html in headless Chromium (Debian's package): installed here when
# absent and this user can (root with apt-get, as CI runs); otherwise those tests skip, loudly.
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Debian's chromium for the browser tests"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null \
	      || echo "WARNING: installing chromium failed: the browser tests will be SKIPPED"; \
	  else \
	    echo "WARNING: chromium is absent and cannot be installed here (needs root and apt-get):" \
	         "the browser tests will be SKIPPED"; \
	  fi; }

# The default run spreads test files over the cores (pytest-xdist; a file's tests stay on one
# worker, so module fixtures such as the campaign tests' LocalCluster are made once).
TEST_WORKERS ?= auto
test: $(STAMP) browser
	$(PY) -m pytest -q -n $(TEST_WORKERS) --maxprocesses=4 --dist loadfile
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

bench: $(STAMP)
	for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
