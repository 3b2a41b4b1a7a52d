# Every set-up step lives here, so a fresh clone needs only `make demo` and `make test`.
#   make test                  tests on Blender 5.3 (bpy 5.3.1, Python 3.13) in .venv
#   make test BLENDER=4.5      the same on the oldest supported release (bpy 4.5 LTS, Python 3.11)
#   make test-vulkan           the GPU tests again on Vulkan (Mesa lavapipe: apt-get install mesa-vulkan-drivers)
#   make demo                  the main job on the built-in example, written under out/
#   make zip                   dist/c3rc_reflections-<version>.zip, built and validated by Blender's tool
#   make compare-examples      every example against Cycles: docs/COMPARE.md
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
# The GPU backend is chosen explicitly: `make test` runs on OpenGL (a Vulkan ICD file that does not exist
# hides any Vulkan driver), `make test-vulkan` on lavapipe; the tests check they got the one asked for.
NO_VULKAN_ICD := /nonexistent/c3rc-no-vulkan-icd.json
LAVAPIPE_ICD ?= $(firstword $(wildcard /usr/share/vulkan/icd.d/lvp_icd.*.json))

.PHONY: venv test test-vulkan demo zip lint format bench stability doctor clean compare-examples

venv: $(STAMP)

$(STAMP): $(LOCK) pyproject.toml
	@py=$$(tools/find_python.sh $(PY_VERSION)) || exit 1; \
	  if [ ! -x $(PY) ]; then echo "creating $(VENV) with $$py"; "$$py" -m venv $(VENV) || exit 1; fi
	$(PY) -m pip install --quiet --disable-pip-version-check -r $(LOCK)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $@

test: $(STAMP)
	VK_ICD_FILENAMES=$(NO_VULKAN_ICD) C3RC_EXPECT_BACKEND=OPENGL $(PY) -m pytest $(PYTEST_ARGS)

test-vulkan: $(STAMP)
	@if [ "$(BLENDER)" != 5.3 ]; then echo "test-vulkan: Blender $(BLENDER) draws with OpenGL only; use BLENDER=5.3"; exit 1; fi
	@if [ -z "$(LAVAPIPE_ICD)" ] || [ ! -f "$(LAVAPIPE_ICD)" ]; then \
	  echo "test-vulkan: no lavapipe ICD in /usr/share/vulkan/icd.d: apt-get install mesa-vulkan-drivers"; \
	  echo "             (or pass LAVAPIPE_ICD=/path/to/lvp_icd.x86_64.json)"; exit 1; fi
	VK_ICD_FILENAMES=$(LAVAPIPE_ICD) C3RC_EXPECT_BACKEND=VULKAN $(PY) -m pytest -m gpu $(PYTEST_ARGS)

# The demo and the benchmarks draw with OpenGL as the tests do (EEVEE, in the comparison's sweep,
# crashes bpy 5.3.1 on lavapipe; the benchmark figures are llvmpipe's OpenGL ones).
demo bench: export VK_ICD_FILENAMES := $(NO_VULKAN_ICD)

EXAMPLES := teapot_like concave_bowl planar_mirror intersecting_sphere sphere_over_floor concave_dish \
  sphere_and_figure chrome_torus glossy_sheet brushed_sphere

demo: $(STAMP)
	$(PY) examples/scenes.py --out out/examples
	@for s in $(EXAMPLES); do \
	  $(VENV)/bin/c3rc render out/examples/$$s.blend --out out/$$s.png --stats out/$$s.json || exit 1; \
	done
	$(PY) tools/contact_sheet.py --out out/examples.png $(EXAMPLES:%=out/%.png)
	$(VENV)/bin/c3rc compare out/examples/teapot_like.blend --out out/compare
	@echo "demo: renders and stats in out/ (all of them in out/examples.png); the comparison with Cycles,"
	@echo "      error against run time included, in out/compare/report.html and out/compare/report.md"

# Every example against Cycles (about 25 minutes here), summed up in docs/COMPARE.md.
compare-examples: export VK_ICD_FILENAMES := $(NO_VULKAN_ICD)
compare-examples: $(STAMP)
	$(PY) examples/scenes.py --out out/examples
	@for s in $(EXAMPLES); do \
	  $(VENV)/bin/c3rc compare out/examples/$$s.blend --out out/compare-examples/$$s --quick --no-eevee || exit 1; \
	done
	$(PY) tools/compare_table.py --out docs/COMPARE.md $(EXAMPLES:%=out/compare-examples/%)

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
