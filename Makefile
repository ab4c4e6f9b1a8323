# One command to set up and run, one to set up and test (see README.md).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EXTRAS ?= dev,ray,postgres,nlp,minlp

.PHONY: install run serve simulate test bench clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# torch first, pinned: a looser requirement would pull a multi-GB CUDA build
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e ".[$(EXTRAS)]"
	touch $@

install: $(BIN)/.installed

run: serve

serve: install
	$(BIN)/resched serve --host 127.0.0.1 --port 8000

simulate: install
	$(BIN)/resched simulate --controller milp --case beijing --steps 3 --seed 0 --out out/simulate

test: install
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python -m bench.mpc

clean:
	rm -rf $(VENV) out .pytest_cache
