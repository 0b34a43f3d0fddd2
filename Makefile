# Two commands on a fresh machine: `make demo` and `make test`. Both create .venv when it is
# missing or older than pyproject.toml.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
DEMO   ?= stores/demo

.PHONY: venv test demo bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

demo: $(STAMP)
	rm -rf $(DEMO)
	$(VENV)/bin/crustflow simulate $(DEMO)/incoming --cruise DEMO01 --dives 3 --minutes 6 --decimate 8 --labels --seed 1
	$(VENV)/bin/crustflow ingest $(DEMO)/incoming/DEMO01 --store $(DEMO)/DEMO01.zarr
	$(VENV)/bin/crustflow train --store $(DEMO)/DEMO01.zarr --dive DEMO01-D02 --cv-dive DEMO01-D01 --name demo
	$(VENV)/bin/crustflow process --store $(DEMO)/DEMO01.zarr
	$(VENV)/bin/crustflow summary --store $(DEMO)/DEMO01.zarr
	$(VENV)/bin/crustflow export --store $(DEMO)/DEMO01.zarr --dive DEMO01-D01 --dive DEMO01-D02 --dive DEMO01-D03 --out $(DEMO)/exports
	$(VENV)/bin/crustflow frames --store $(DEMO)/DEMO01.zarr --dive DEMO01-D02 --section 0 --out $(DEMO)/figures
	$(VENV)/bin/crustflow report --store $(DEMO)/DEMO01.zarr --out $(DEMO)/report
	$(VENV)/bin/crustflow status --store $(DEMO)/DEMO01.zarr
	@echo
	@echo "demo outputs:"
	@echo "  report      $(DEMO)/report/report.html (open it in a browser; figures in $(DEMO)/report/figures)"
	@echo "  exports     $(DEMO)/exports/<dive>/ (CSVs, Cloud-Optimized GeoTIFFs and a GeoPackage for QGIS)"
	@echo "  frames      $(DEMO)/figures/"
	@echo "  store       $(DEMO)/DEMO01.zarr (results/summary.json, results/<dive>/maps, records/)"
	@echo "  ship files  $(DEMO)/incoming/DEMO01, simulator truth in $(DEMO)/incoming/DEMO01-truth"

bench: $(STAMP)
	$(PY) -m benchmarks

clean:
	rm -rf $(VENV) .pytest_cache
