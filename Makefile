# Model-based design toolchain for multirotor flight control.
# `make sil` and `make test` are the two commands of the README; both build
# their own virtual environment first.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= results/sil
CAMPAIGN ?= default
ARGS   ?=

.PHONY: help venv sil sil-literal sil-airframes codegen fmu cosim cross pil hil test mutation pin tune bench campaign campaign-bench docs docs-ref docs-serve clean distclean

help:            ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-12s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,docs]'
	@touch $(STAMP)

venv: $(STAMP)   ## create .venv and install the toolchain (editable)

sil: $(STAMP)    ## fly the paper's experiments with every registered law; table, JSON, NPZ, ULog, plots and Rerun recordings in results/sil
	$(PY) -m mbd sil --ulog --rerun --out $(OUT) $(ARGS)

sil-literal: $(STAMP) ## the same with the paper-literal laws (section 4a refinements off)
	$(PY) -m mbd sil --ulog --variant literal --out results/sil-literal $(ARGS)

sil-airframes: $(STAMP) ## the same experiments on every airframe preset but the vehicle's (gains as committed); results/sil-<airframe>
	for a in $$($(PY) -c "from mbd.models.airframe import current, presets; print(*(p for p in presets() if p != current().name))"); do \
	  $(PY) -m mbd sil --airframe $$a --no-plots --out results/sil-$$a $(ARGS) || exit 1; done

test: $(STAMP)   ## run the test suite
	$(PY) -m pytest -q $(ARGS)

mutation: $(STAMP) ## break the code in a copy, one listed break at a time (tests/mutations.toml); each must fail its named tests
	$(PY) tests/mutate.py $(ARGS)

pin: $(STAMP)    ## rewrite tests/pinned/sil_figures.json from a fresh make sil (deliberately: when a law or the gains change)
	$(PY) tests/pin_sil.py

codegen: $(STAMP) ## generate C controllers and plants (double and float) into generated/, build the host library
	$(PY) -m mbd codegen

fmu: $(STAMP)    ## build FMI 2.0 and 3.0 Co-Simulation FMUs of the controllers and the plant into build/fmu
	$(PY) -m mbd fmu

cosim: $(STAMP)  ## fly every experiment as controller FMU + plant FMU in fmpy (our master) and via SSP; results/cosim
	$(PY) -m mbd cosim $(ARGS)

cross: $(STAMP)  ## cross-compile the float controllers for a Cortex-M4F (arm-none-eabi-gcc); size and stack report in build/cross
	$(PY) -m mbd cross

pil: $(STAMP)    ## run them on an emulated STM32F405 (QEMU netduinoplus2) against host and double builds; instructions vs budgets in build/pil
	$(PY) -m mbd pil

hil: $(STAMP)    ## closed loop: the float controllers' firmware on QEMU netduinoplus2 flies the plant over MAVLink 2; results/hil
	$(PY) -m mbd hil $(ARGS)

tune: $(STAMP)   ## tune every law with the same optimiser and budget; rewrites models/params/gains_*.toml
	$(PY) -m mbd tune $(ARGS)

bench: $(STAMP)  ## benchmark: wall time and real-time factor of each experiment (medians), compile time apart; results/bench/bench.json
	$(PY) -m mbd bench $(ARGS)

campaign: $(STAMP) ## robustness campaign on Dask (CAMPAIGN=default or service, models/campaigns/); rows, report, plots in results/campaign/<name>
	$(PY) -m mbd campaign $(CAMPAIGN) $(ARGS)

campaign-bench: $(STAMP) ## flights per second of the same campaign with 1 and with 2 Dask workers
	$(PY) -m mbd campaign $(CAMPAIGN) --bench $(ARGS)

docs-ref: $(STAMP) ## regenerate the references in docs/reference/ (parameters, CLI, file formats, schema, tests) from the code
	$(PY) -m mbd.app.docs

docs: $(STAMP)   ## build the documentation site into build/docs (mkdocs --strict; results pages from whatever results/ holds)
	$(PY) -m mkdocs build --strict --site-dir build/docs

docs-serve: $(STAMP) ## serve the documentation on http://127.0.0.1:8000 while you edit it
	$(PY) -m mkdocs serve

clean:           ## remove build outputs and results (keeps .venv)
	rm -rf build results .pytest_cache

distclean: clean ## also remove the virtual environment
	rm -rf $(VENV)
