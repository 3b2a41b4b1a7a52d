# Every set-up step lives here, so a fresh clone needs only `make demo` and `make test`.
#   make test                  tests on Blender 5.3 (bpy 5.3.1, Python 3.13) in .venv
#   make test BLENDER=4.5      the same on the oldest supported release (bpy 4.5 LTS, Python 3.11)
#   make demo                  the main job on the built-in example, written under out/
#   make zip                   dist/c3rc_reflections-<version>.zip, built and validated by Blender's tool
#   make lint | format | bench | stability | clean

BLENDER ?= 5.3
ifeq ($(BLENDER),5.3)
  PY_VERSION := 3.13
  VENV := .venv
else ifeq ($(BLENDER),4.5)
  PY_VERSION := 3.11
  VENV := .venv-4.5
else
  $(error BLENDER must be 5.3 or 4.5, not '$(BLENDER)')
endif
LOCK := requirements/blender-$(BLENDER).txt
PY := $(VENV)/bin/python
STAMP := $(VENV)/.c3rc-installed
PYTEST_ARGS ?=

.PHONY: venv test demo zip lint format bench stability doctor clean

venv: $(STAMP)

$(STAMP): $(LOCK) pyproject.toml
	@py=$$(tools/find_python.sh $(PY_VERSION)) || exit 1; \
	  if [ ! -x $(PY) ]; then echo "creating $(VENV) with $$py"; "$$py" -m venv $(VENV) || exit 1; fi
	$(PY) -m pip install --quiet --disable-pip-version-check -r $(LOCK)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $@

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

EXAMPLES := teapot_like concave_bowl planar_mirror intersecting_sphere sphere_over_floor

demo: $(STAMP)
	$(PY) examples/scenes.py --out out/examples
	@for s in $(EXAMPLES); do \
	  $(VENV)/bin/c3rc render out/examples/$$s.blend --out out/$$s.png --stats out/$$s.json || exit 1; \
	done
	$(PY) tools/contact_sheet.py --out out/examples.png $(EXAMPLES:%=out/%.png)
	$(VENV)/bin/c3rc compare out/examples/teapot_like.blend --out out/compare
	@echo "demo: renders and stats in out/ (all four in out/examples.png); the comparison with Cycles,"
	@echo "      error against run time included, in out/compare/report.html and out/compare/report.md"

zip: $(STAMP)
	$(PY) tools/build_zip.py --out dist

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(VENV)/bin/c3rc bench --markdown docs/BENCHMARKS.md --json out/bench.json

stability: $(STAMP)
	$(VENV)/bin/c3rc stability --json out/stability.json --markdown out/stability.md

doctor: $(STAMP)
	$(VENV)/bin/c3rc doctor

clean:
	rm -rf .venv .venv-4.5 dist out build *.egg-info
