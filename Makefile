# vastworld: `make demo`, `make test`, `make bench`. Each first runs scripts/install-deps.
CARGO ?= cargo
OUT ?= out
# lavapipe: pin its thread count so timings are comparable between runs.
export LP_NUM_THREADS ?= 2

.PHONY: deps demo test lint bench clean

deps:
	bash scripts/install-deps

demo: deps
	$(CARGO) build --release
	./target/release/vastworld devices
	./target/release/vastworld demo -o $(OUT)

test: deps
	$(CARGO) fmt --check
	$(CARGO) clippy --all-targets -- -D warnings
	$(CARGO) test
	$(CARGO) build --release
	./target/release/vastworld devices
	./target/release/vastworld selftest
	bash scripts/cpp-example

bench: deps
	$(CARGO) bench

clean:
	$(CARGO) clean
	rm -rf $(OUT)
