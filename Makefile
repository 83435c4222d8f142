# Quick start: `make demo` (install + track the sample MRI), `make test` (install test extras + run the suite).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PIP    := $(BIN)/python -m pip install --disable-pip-version-check -q

.PHONY: demo test install bench bench-speed bench-css bench-css-tracking bench-robust bench-seed-noise bench-sysid bench-compile bench-illumination bench-objects bench-smooth bench-pfmt bench-shapes bench-evidence bench-interp docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(PIP) -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(PIP) -e '.[test,video,dask]'
	touch $@ $(VENV)/.installed

install: $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/pfseg track sample_data/colin27_ventricles.nii.gz \
	    --init sample_data/colin27_ventricles_init.png -c configs/mri.yaml -o out/demo --overwrite --quiet
	@echo "demo outputs in out/demo/: report.html (open it first), overview.png, masks/, mask.nii.gz, contours.json, report.json"

# lint, format and types first (seconds), the numba kernels compiled once (not once per pytest worker),
# then the suite on both cores
test: $(VENV)/.installed-test
	$(BIN)/ruff check pfseg tests benchmarks
	$(BIN)/ruff format --check pfseg tests benchmarks
	$(BIN)/mypy
	$(BIN)/pfseg compile
	$(BIN)/python -m pytest -n 2 --dist worksteal --durations=10

bench: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.accuracy --markdown benchmarks/accuracy.md

# held-out seeds only: the development seeds (--split dev) are for tuning; see benchmarks/robust.py
bench-robust: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.robust --split heldout --kinds a,b,c,d,e,f,g,h,i,real \
		--markdown benchmarks/robust.md --json benchmarks/robust.json
	$(BIN)/python -m benchmarks.robust --split heldout --kinds j,k --markdown benchmarks/robust_jk.md
	$(BIN)/python -m benchmarks.robust --split heldout --kinds j,k --methods deform_pfmt \
		--set energy.illumination=field --markdown benchmarks/robust_jk_field.md

# how far pfseg's own sampling moves each kind's held-out mean: the defaults at three --seed values (about
# two hours; resumable: every case's rows are kept under benchmarks/.cache/seed_noise/ per version of pfseg)
bench-seed-noise: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.seed_noise --split heldout --pfseg-seeds 0,1,2 --markdown benchmarks/seed_noise.md

# K and AR(1) recovered from known deformations, over seeds (the README's sysid figures)
bench-sysid: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.sysid_recovery --markdown benchmarks/sysid.md

# the configuration reference, generated from the schema (tests/test_docs.py fails when it is stale)
docs: $(VENV)/.installed
	$(BIN)/pfseg config show --schema --markdown > docs/configuration.md

# numba's first-run compile time and the run after it (the README's figure)
bench-compile: $(VENV)/.installed
	$(BIN)/python -m benchmarks.compile_time --markdown benchmarks/compile.md

# PF-MT over the illumination against the full-dimension PF and no illumination, kind (j), held-out seeds
bench-illumination: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.illumination --split heldout --markdown benchmarks/illumination.md \
		--plot docs/images/illumination_comparison.png
	$(BIN)/python -m benchmarks.illumination --split heldout --reversal-stats --markdown benchmarks/reversal.md

bench-css: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.css_minima --markdown benchmarks/css.md

# covariance scaled sampling against the state-transition prior, 16 particles each, held-out seeds 1000-1004
bench-css-tracking: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.css_tracking --split heldout --seeds 1000-1004 \
		--markdown benchmarks/css_tracking.md --json benchmarks/css_tracking.json

# the smoother with and without its moves, held-out seeds: 20 of the outlier kind, 5 of every other, real anatomy
bench-pfmt: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.sensor_field --split heldout --runs 100 --markdown benchmarks/sensor_field.md \
		--plot docs/images/sensor_field_rmse.png --sweep 25,50,100,200,400 --sweep-plot docs/images/sensor_field_particles.png

bench-evidence: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.evidence --split heldout --seeds 20 --markdown benchmarks/evidence.md

bench-shapes: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.shape_activity --split heldout --seeds 20 --markdown benchmarks/shape_activity.md \
		--plot docs/images/shape_activity_sweep.png

bench-smooth: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.smoothing --split heldout \
		--kinds c,a:1000-1004,b:1000-1004,d:1000-1004,e:1000-1004,f:1000-1004,g:1000-1004,h:1000-1004,i:1000-1004,real \
		--markdown benchmarks/smoothing.md --json benchmarks/smoothing.json

# several objects in one run against each tracked alone, real anatomy (docs/benchmarks.md)
bench-objects: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.objects --seeds 0-9 --cli --markdown benchmarks/objects.md

# outlines on every k-th slice: pfseg against copying the nearest key, signed-distance interpolation and ITK's
# morphological contour interpolation (the optional bench extra), on every real structure (docs/benchmarks.md)
bench-interp: $(VENV)/.installed-bench
	$(BIN)/python -m benchmarks.interp --k 3,5,10,20 --markdown benchmarks/interp.md --json benchmarks/interp.json

$(VENV)/.installed-bench: pyproject.toml $(VENV)/.installed-test
	$(PIP) -e '.[test,video,dask,bench]'
	touch $@

bench-speed: $(VENV)/.installed-test
	$(BIN)/python -m benchmarks.speed --memory --markdown benchmarks/speed.md

clean:
	rm -rf $(VENV) out .pytest_cache
