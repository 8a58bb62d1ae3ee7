# labtwin: the two front-door commands are `make run` and `make test` (README).
VENV ?= .venv
SCENARIO ?= scenarios/ideal.yaml
OUT ?= runs/$(basename $(notdir $(SCENARIO)))
PYTEST_ARGS ?=

.PHONY: install run test lint docs bench clean

install:
	@bash scripts/install.sh

run: install
	rm -rf $(OUT)
	$(VENV)/bin/labtwin run $(SCENARIO) --out $(OUT)

test: install
	$(VENV)/bin/python -m pytest $(PYTEST_ARGS)

lint: install
	$(VENV)/bin/ruff check src tests bench

docs: install
	$(VENV)/bin/python -m labtwin_cli.parameters_doc > docs/parameters.md
	$(VENV)/bin/python -m labtwin_cli.results_doc > docs/results.md

bench: install
	$(VENV)/bin/python bench/graph_rtf.py

clean:
	rm -rf $(VENV) ros2_ws/build ros2_ws/log runs
