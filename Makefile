# Two entry points (README): `make reproduce` and `make test`. Both create or reuse .venv.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.hexalign-installed

.PHONY: reproduce test bench clean

# compileall: the editable install leaves the sources uncompiled, and where PYTHONDONTWRITEBYTECODE is set
# (CI, this project's machines) every command would compile them again (~0.15 s of each command's start-up)
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	$(BIN)/python -m compileall -q hexalign design models synthesis verify
	touch $(STAMP)

reproduce: $(STAMP)
	$(BIN)/hexalign reproduce $(DESIGN) --out $(or $(OUT),out)

# two workers, each test file on one of them (module fixtures such as the reproduce run are built once)
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

bench: $(STAMP)
	for b in cli fk hinf certificate loop dynamics; do $(BIN)/python benchmarks/$$b.py || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache
