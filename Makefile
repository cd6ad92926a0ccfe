# hilbench: one non-recursive Makefile. Each module lists its sources and
# targets in <dir>/module.mk, included below; all output goes under $(BUILD).
#
#   make             build everything into build/ (binaries in build/bin/)
#   make test        build and run every test
#   make check       the tests under AddressSanitizer + UBSan, ring tests under TSan
#   make bench       benchmarks, JSON in build/bench/
#   make fuzz        each fuzz target for FUZZ_SECONDS under libFuzzer (needs clang)
#   make run         run scenarios/default.ini, summary and plots in runs/default/
#   make install-linuxcnc  the HAL component into LinuxCNC's module directory (root)
#   make campaigns   the paper's campaigns (docs/campaigns.md; campaign/module.mk)
#   make clean

BUILD    ?= build
PREFIX   ?= /usr/local
DESTDIR  ?=
CC       ?= cc
CFLAGS   ?= -O2 -g -Wall -Wextra -std=c11
# Results are the same either way (the vectorizer reassociates nothing), but at -O2
# GCC's SLP vectorizer merges adjacent field stores and loads of a struct into 16-byte
# ones, and a 16-byte load of what was stored as narrower fields cannot be forwarded
# from the stores: the CPU waits for them to retire. Messages built and read field by
# field are the stages' hot path; the in-process loop runs 5 % faster without it.
OPT_CFLAGS ?= -fno-tree-slp-vectorize
# The hot path of a frame (LOOP_HOT_SRC, loop/module.mk: the plant, the stages, their
# shmwire drivers, loop/) is built at -O3 and also into GCC's intermediate language,
# beside the ordinary code, and links are link-time optimisations: a frame calls a
# dozen small functions of other files (ctrl_step, ifmodel_adc, faults_fb, plant_frame,
# ...), which the linker then inlines. The in-process loop runs about 7 % faster for
# the inlining and 4 % for -O3 (the plant alone 5 %). Neither changes a floating-point
# operation (no -ffast-math; without FMA in the target nothing can be contracted).
# HOT_CFLAGS= builds without it (GCC's flags: with clang, HOT_CFLAGS=-O3).
HOT_CFLAGS ?= -O3 -flto=auto -ffat-lto-objects
CPPFLAGS += -D_GNU_SOURCE -I. -I$(BUILD)/gen
LDFLAGS  ?=
LDLIBS   += -lm -lpthread -lrt

BIN := $(BUILD)/bin
OBJ := $(BUILD)/obj
LIB := $(BUILD)/lib
GEN := $(BUILD)/gen

LIBS_LCM  := -llcm
LIBS_INIH := -linih
LIBS_GSL  := -lgsl -lgslcblas
LIBS_JSON := -ljansson
LIBS_CRYPTO := -lcrypto

# The top floor's libraries in link order: hil's commands, then the engines and readers
# they and the tools share (campaign/, metrics/, plot/, rundir/, runlog/).
TOP_LIBS = $(LIB)/libhil.a $(LIB)/libcampaign.a $(LIB)/libmetrics.a $(LIB)/libplot.a \
	$(LIB)/librundir.a $(LIB)/librunlog.a

# Filled in by the module.mk files.
BINS        :=
TESTS       :=
CHECK_TESTS :=
TSAN_TESTS  :=
BENCHES     :=

objs = $(patsubst %.c,$(OBJ)/%.o,$(1))
link = @mkdir -p $(@D) && echo "  LD      $@" && $(CC) $(CFLAGS) $(OPT_CFLAGS) $(HOT_CFLAGS) $(LDFLAGS) -o $@ $^ $(LDLIBS)
archive = @mkdir -p $(@D) && echo "  AR      $@" && rm -f $@ && ar rcs $@ $^

.PHONY: all deps test check bench run clean install paper test-can doctor-eval fuzz
all: deps

DEPS_STAMP := $(BUILD)/.deps-ok
$(DEPS_STAMP): scripts/deps.sh
	@sh scripts/deps.sh
	@mkdir -p $(@D) && touch $@
deps: $(DEPS_STAMP)

$(OBJ)/%.o: %.c | $(DEPS_STAMP) $(GEN)/.stamp
	@mkdir -p $(@D)
	@echo "  CC      $<"
	@$(CC) $(CPPFLAGS) $(CFLAGS) $(OPT_CFLAGS) -MMD -MP -c -o $@ $<

include common/module.mk
include msg/module.mk
include shm/module.mk
include plant/module.mk
include scenario/module.mk
include node/module.mk
include loop/module.mk
include plantd/module.mk
include motion/module.mk
include metrics/module.mk
include runlog/module.mk
include rundir/module.mk
include plot/module.mk
include ctrld/module.mk
include can/module.mk
include iod/module.mk
include faultd/module.mk
include examples/module.mk
include logd/module.mk
include tools/module.mk
include doctor/module.mk
include contour/module.mk
include tests/can/module.mk
include scope/module.mk
include web/module.mk
include linuxcnc/module.mk
include hil/module.mk
include campaign/module.mk
include tests/module.mk
include tests/fuzz/module.mk

all: $(BINS) $(TESTS)

# Every test prints "ok - NAME" / "not ok - NAME" lines and "N passed, N failed".
# As root, this build's HAL component goes where LinuxCNC loads it first (the LinuxCNC
# test runs it; otherwise hil run says how to install it).
TEST_PRE := $(if $(and $(filter 0,$(shell id -u)),$(wildcard $(LINUXCNC_MODINC))),install-linuxcnc)
test: all $(TEST_PRE)
	@HIL_BUILD=$(BUILD) sh tests/run.sh $(TESTS)

# make run: the default scenario, its summary on stdout, plots in runs/default/.
run: all
	$(BIN)/hil run scenarios/default.ini --out runs/default

# make keys: docs/keys.md, every scenario key from the table hil checks them with.
.PHONY: keys
keys: $(BIN)/hil
	$(BIN)/hil run --keys > docs/keys.md

# make paper: the paper's experiments side by side with the paper (docs/paper.md).
paper: all $(BIN)/paper $(BIN)/calibrate
	$(BIN)/paper docs/paper.md

check:
	$(MAKE) BUILD=build/asan HOT_CFLAGS= CFLAGS='-O1 -g -Wall -Wextra -std=c11 -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined' all
	HIL_BUILD=build/asan ASAN_OPTIONS=detect_leaks=1 sh tests/run.sh $(patsubst $(BUILD)/%,build/asan/%,$(CHECK_TESTS))
	$(MAKE) BUILD=build/tsan HOT_CFLAGS= CFLAGS='-O1 -g -Wall -Wextra -std=c11 -fsanitize=thread' $(patsubst $(BUILD)/%,build/tsan/%,$(TSAN_TESTS))
	HIL_BUILD=build/tsan TSAN_OPTIONS=halt_on_error=1 sh tests/run.sh $(patsubst $(BUILD)/%,build/tsan/%,$(TSAN_TESTS))

perf:  all $(BENCHES)
	@mkdir -p $(BUILD)/bench
	@set -e; for b in $(BENCHES); do echo "== $$b"; HIL_BUILD=$(BUILD) $$b $(BUILD)/bench; done

# make fuzz: every target of tests/fuzz/ under clang's libFuzzer with ASan and UBSan,
# FUZZ_SECONDS each (one after the other, niced), on a work copy of its corpus; crash
# inputs go to tests/fuzz/crashes/NAME/; build/fuzz/report.txt gets the executions and
# crashes per target. FUZZ_RUNS=N runs N inputs per target instead of a time.
FUZZ_SECONDS ?= 60
FUZZ_RUNS ?=
FUZZ_CFLAGS := -O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined \
	-fno-sanitize-recover=undefined -DFUZZ_LIBFUZZER
fuzz: deps
	@command -v clang >/dev/null 2>&1 || { echo "make fuzz: needs clang and its libFuzzer runtime:"; \
	  echo "  sudo apt-get install -y --no-install-recommends clang libclang-rt-14-dev"; exit 1; }
	$(MAKE) BUILD=build/fuzz CC=clang OPT_CFLAGS= HOT_CFLAGS= CFLAGS='$(FUZZ_CFLAGS)' \
	  GEN_CFLAGS='-O1 -g -std=c11 -w -fsanitize=fuzzer-no-link,address,undefined' fuzz-bins
	@FUZZ_RUNS='$(FUZZ_RUNS)' sh tests/fuzz/run.sh build/fuzz $(FUZZ_SECONDS) $(FUZZ_NAMES)

install: all
	install -d $(DESTDIR)$(PREFIX)/bin
	install -m 755 $(BINS) $(DESTDIR)$(PREFIX)/bin

clean:
	rm -rf $(BUILD) build/asan build/tsan build/fuzz

-include $(shell find $(OBJ) -name '*.d' 2>/dev/null)
