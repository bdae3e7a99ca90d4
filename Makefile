# Two commands do all set-up: `make demo` runs the main job, `make test` the tests.
# Each creates .venv and installs the package (with the ROS 2 wheels from PyPI)
# when missing or when setup.py changed; otherwise the install step is a no-op.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast bench install docs check-docs clean

# The docs extra too: test/test_docs.py builds the site (mkdocs build --strict) when mkdocs is installed.
$(STAMP): setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[ros,test,docs]'
	touch $(STAMP)

install: $(STAMP)

# The demo: the flutter-speed scenario through ROS 2 (sim, Volterra MPC, LQR, mux and recorder, each
# its own process), switched from MPC to LQR half-way and recorded; then the bag is analysed offline.
DEMO_BAG := runs/demo_switch_$(shell date +%Y%m%d_%H%M%S)
demo: $(STAMP)
	$(VENV)/bin/aeroelastic run config/scenarios/demo_switch.yaml --ros --out $(DEMO_BAG)
	$(VENV)/bin/aeroelastic analyze $(DEMO_BAG) --plot $(DEMO_BAG).png

# Two passes: the tests that need no real ROS processes of their own (the heavy in-process studies and the Dask
# clusters among them) spread over two workers, file by file, the files with the most heavy tests first (each
# pytest worker reserves its own ROS domain; the order: test/conftest.py), then the slow end-to-end ones, one at a time, so that no other test competes with their
# processes for the two cores.
test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder -m "not slow" test
	$(PY) -m pytest -q -m slow test

# Skips the slow end-to-end tests (real ROS processes) and the heavy in-process ones; CI runs them all.
test-fast: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder -m "not slow and not heavy" test

bench: $(STAMP)
	for b in bench/bench_*.py; do $(PY) $$b || exit 1; done

# The documentation site (mkdocs.yml): every page of docs/ and the API reference, into site/ (not in git);
# --strict: a broken link, anchor or reference fails the build.
docs: $(STAMP)
	test -x $(VENV)/bin/mkdocs || $(PY) -m pip install --quiet -e '.[docs]'
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

# Every measured number of the README and docs/ against the command named next to it, run in a clean clone of
# HEAD (scripts/check_docs_numbers.py; long: the envelope, the tuning studies); the table goes to
# runs/docs_numbers/status.md.
check-docs: $(STAMP)
	$(PY) scripts/check_docs_numbers.py --timeout 900

clean:
	rm -rf $(VENV) build *.egg-info site
