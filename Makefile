# treespec: `make demo` and `make test` work on a fresh clone; both create
# .venv and install the project into it first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test test-slow lint schema bench bench-results clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[dev,plot,learn,bench,sim]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/treespec demo examples/panda_reach.yaml -o out/demo --force

# the suite writes only into temporary folders (tests/conftest.py), no bytecode either
test: $(STAMP)
	PYTHONDONTWRITEBYTECODE=1 $(BIN)/python -m pytest -q --durations=15

test-slow: $(STAMP)
	PYTHONDONTWRITEBYTECODE=1 $(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check treespec tests benchmarks tasks tools
	$(BIN)/mypy treespec

schema: $(STAMP)
	$(BIN)/python -c "import pathlib, treespec.spec as s; t = s.schema_json(); \
	  [pathlib.Path(p).write_text(t) for p in ('schemas/treespec.schema.json', \
	   'treespec/spec/treespec.schema.json')]"

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_compile.py
	$(BIN)/python benchmarks/bench_call.py
	$(BIN)/python benchmarks/bench_export.py
	$(BIN)/python benchmarks/bench_scaling.py
	$(BIN)/python benchmarks/bench_train.py
	$(BIN)/python benchmarks/bench_learned_c.py
	$(BIN)/python benchmarks/bench_params.py
	$(BIN)/python benchmarks/bench_torch_compile.py

# the long ones: the three Panda tasks (about 15 min) and LASA (about 20 min)
bench-results: $(STAMP)
	$(BIN)/python benchmarks/bench_tasks.py --seeds 5 --epochs 60
	$(BIN)/python benchmarks/bench_lasa.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
