# vastworld: `make demo`, `make test`, `make bench`. Each first runs scripts/install-deps.
CARGO ?= cargo
OUT ?= out
# lavapipe: pin its thread count so timings are comparable between runs.
export LP_NUM_THREADS ?= 2

PREFIX ?= /usr/local

.PHONY: deps demo test lint bench clean install

deps:
	bash scripts/install-deps

demo: deps
	$(CARGO) build --release
	./target/release/vastworld devices
	./target/release/vastworld demo -o $(OUT)

test: deps
	$(CARGO) fmt --check
	$(CARGO) clippy --all-targets -- -D warnings
	@# The tests read only the repository (tests/data and generated fixtures): no source
	@# names ../shared, and the benchmarks' data set is hidden behind an empty directory.
	@! grep -rn --include='*.rs' '\.\./shared' src tests benches || \
		{ echo "make test: the sources above read ../shared; tests must pass on a clone alone"; exit 1; }
	mkdir -p target/no-data
	VASTWORLD_DATA=$(CURDIR)/target/no-data $(CARGO) test
	$(CARGO) build --release
	./target/release/vastworld devices
	./target/release/vastworld selftest
	bash scripts/cpp-example

# The C ABI as a package: header, shared and static library, CMake config, pkg-config.
install: deps
	$(CARGO) build --release
	bash scripts/install-lib $(PREFIX)

bench: deps
	$(CARGO) bench

clean:
	$(CARGO) clean
	rm -rf $(OUT)
