# aanexo: `make run` (the main job) and `make test` (everything) work on a fresh machine:
# they create .venv if missing, install what they need from this project's own files, and build
# the Rust extension in release mode.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.aanexo-deps
OUT    ?= results

.PHONY: run test build build-main rust-test lint py-test bench fmt clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "maturin>=1.5,<2"
	touch $@

# Build the extension (release) into the venv, with the dev extras (test oracles, linters).
build: $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) $(BIN)/maturin develop --release --quiet --extras dev

# The same with only what the main job needs (no test oracles).
build-main: $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) $(BIN)/maturin develop --release --quiet

# The main job: every experiment of the paper's Section 5, its figures and the report.
# `make run ROBUSTNESS_RUNS=1000`: the robustness section over the full 1000 plants (the default
# is aanexo.report.ROBUSTNESS_RUNS, 200).
run: build-main
	$(BIN)/aanexo reproduce --out $(OUT) $(if $(ROBUSTNESS_RUNS),--robustness-runs $(ROBUSTNESS_RUNS))
	$(BIN)/aanexo model export-urdf paper -o $(OUT)/paper.urdf

rust-test:
	cargo test -p aanexo-core --release

lint: build
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --release -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc -p aanexo-core --no-deps --quiet
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	MYPYPATH=python $(BIN)/python -m mypy.stubtest aanexo._core \
		--allowlist python/aanexo/_core.stubtest-allowlist

py-test: build
	$(BIN)/pytest -q

test: rust-test lint py-test

bench: build
	cargo bench -p aanexo-core
	$(PY) benchmarks/dynamics_vs_pinocchio.py
	$(PY) benchmarks/fuzzy_vs_skfuzzy.py
	$(PY) benchmarks/emg_vs_scipy.py
	$(PY) benchmarks/peer_pinocchio.py
	$(PY) benchmarks/runtime_soak.py
	$(PY) benchmarks/lsl_latency.py
	$(PY) benchmarks/study_scale.py
	$(PY) benchmarks/multi_joint.py

fmt: $(STAMP)
	cargo fmt --all
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf target $(VENV) $(OUT) python/aanexo/*.so .mypy_cache
