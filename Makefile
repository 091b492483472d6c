# The front door. `make demo` sets everything up and runs the bundled example;
# `make test` runs the tests. BLENDER picks the bpy version (one venv per version).
# 4.5 LTS by default: 4.2 LTS left Blender's support in July 2026 (still installable: BLENDER=4.2).
BLENDER ?= 4.5
BPY_4.2 := bpy==4.2.23
BPY_4.5 := bpy==4.5.15
BPY_5.0 := bpy==5.0.1
BPY_5.2 := bpy==5.2.*
PY_4.2 := python3.11
PY_4.5 := python3.11
PY_5.0 := python3.11
# the first python3.13 that runs (a pyenv shim may exist without being active)
PY_5.2 := $(shell for c in python3.13 $$(ls -d $$HOME/.pyenv/versions/3.13*/bin/python3.13 2>/dev/null); do \
            $$c -c '' 2>/dev/null && { echo $$c; break; }; done)
PYTHON ?= $(PY_$(BLENDER))
VENV ?= .venv-$(BLENDER)
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test test-all lint clean print-python extension

install: $(STAMP) browser

# Debian's chromium, for the review page's browser test (tests/cli/test_review_page.py, through Playwright with
# the system browser): installed when missing and apt-get can; otherwise that test is skipped, saying why.
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
.PHONY: browser
browser:
	@command -v chromium >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && \
	  { $(SUDO) apt-get install -y -q chromium || { $(SUDO) apt-get update -q && $(SUDO) apt-get install -y -q chromium; }; }; } \
	  || echo "make: chromium is not installed: the browser test will be skipped"

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q "$(BPY_$(BLENDER))" -e ".[dev,plot]"
	touch $(STAMP)

demo: install
	$(BIN)/python examples/build_scenes.py --out examples/data
	$(BIN)/overlap apply examples/chain5_offset.yaml
	$(BIN)/overlap apply examples/paper/fingers_msd_hair.yaml -q
	$(BIN)/overlap apply examples/fox_tail.yaml -q
	$(BIN)/overlap apply examples/fox_tail_dynamics.yaml -q --preview examples/out/preview --html examples/out/review.html
	$(BIN)/python examples/plot_tail.py examples/data/fox_untailed.blend examples/out/fox_tail_dynamics.blend \
	  examples/out/fox_tail_dynamics.png --armature root --action Run --body b_Hip_01 --frames 0 28 \
	  --bones b_Tail01_012 b_Tail02_013 b_Tail03_014 > /dev/null
	$(BIN)/overlap reset examples/out/chain5_offset.blend -o examples/out/chain5_offset.reset.blend
	@echo "demo outputs (.blend + .report.json): $(CURDIR)/examples/out/"
	@echo "preview (motion-trail still, before/after MP4): $(CURDIR)/examples/out/preview/; review page: $(CURDIR)/examples/out/review.html"

test: install
	$(BIN)/python -m pytest -q

# The generated shots (tests/generated, issue 21) with many more examples than `make test` runs; counter-examples
# are kept in .hypothesis/generated and tried first next time. GENERATED_EXAMPLES=N sets how many.
.PHONY: fuzz
fuzz: install
	HYPOTHESIS_PROFILE=fuzz $(BIN)/python -m pytest tests/generated -q

# Mutation testing (README "Mutation testing"): mutmut over the pure maths ([tool.mutmut] in pyproject.toml: which
# modules, tests/unit as the runner), installed into this venv only (not a dev dependency; not in CI). MUTANTS picks
# some by name, e.g. `make mutate MUTANTS='overlap_cli.rotations*'`; the results stay in mutants/ (`mutmut results`).
.PHONY: mutate
mutate: install
	$(BIN)/pip install -q mutmut==3.8.1
	$(BIN)/mutmut run --max-children 2 $(MUTANTS)

test-all:
	for v in 4.5 5.2 4.2; do $(MAKE) test BLENDER=$$v || exit 1; done

lint: install
	$(BIN)/ruff check overlap_cli tests examples extension farm bench/dynamics.py

clean:
	rm -rf .venv-* examples/out .pytest_cache build dist mutants

# The Blender extension (README "Inside Blender"): dist/overlap-<version>.zip, built and validated with the
# extension tool inside this venv's bpy wheel; its wheels are downloaded from PyPI once into build/wheels/.
extension: install
	$(BIN)/python extension/build.py

print-python:
	@echo $(PYTHON)

# The paper's experiment as a benchmark (bench/README.md): writes bench/results.{json,md} and bench/out/*.png.
# BENCH_ARGS passes options through, e.g. `make bench BENCH_ARGS=--quick`.
.PHONY: bench
bench: install
	$(BIN)/python bench/run.py $(BENCH_ARGS)
	$(BIN)/python bench/production.py
	$(BIN)/python bench/batch_throughput.py
	$(BIN)/python bench/dynamics.py
