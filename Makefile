# Two commands do all the set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= out

.PHONY: run test lint bench clean

$(BIN)/ewb-mj: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	@touch $@

run: $(BIN)/ewb-mj
	$(BIN)/ewb-mj validate --quick --out $(OUT)/validation

test: $(BIN)/ewb-mj
	$(BIN)/python -m pytest -n 2 --dist loadfile

lint: $(BIN)/ewb-mj
	$(BIN)/ruff check .

bench: $(BIN)/ewb-mj
	$(BIN)/ewb-mj bench

clean:
	rm -rf $(VENV) $(OUT) *.egg-info
