# Fuzzing. The targets are tests/fuzz/fuzz_*.c (tests/fuzz/fuzz.h says how).
# `make fuzz` builds them with clang's libFuzzer into build/fuzz and runs each for
# FUZZ_SECONDS on its corpus (tests/fuzz/run.sh); `make test` replays the kept corpus
# and crash inputs with the ordinary build (test_fuzz).
FUZZ_NAMES := runlog csv doctor_csv doctor ini canopen seghdr
FUZZ_OBJS := $(call objs,$(patsubst %,tests/fuzz/fuzz_%.c,$(FUZZ_NAMES)))
FUZZ_LIBS := $(TOP_LIBS) $(LIB)/libdoctor.a $(LIB)/libscenario.a $(LIB)/libplant.a \
	$(LIB)/libcan.a $(LIB)/libiod.a $(LIB)/libmsg.a $(LIB)/libshm.a $(LIB)/libcommon.a
FUZZ_LDLIBS := $(LIBS_INIH) $(LIBS_GSL) $(LIBS_JSON) $(LIBS_LCM)

TESTS += $(BIN)/test_fuzz
CHECK_TESTS += $(BIN)/test_fuzz
$(BIN)/test_fuzz: $(call objs,tests/fuzz/replay.c) $(FUZZ_OBJS) $(FUZZ_LIBS)
	$(link)
$(BIN)/test_fuzz: LDLIBS += $(FUZZ_LDLIBS)

# The libFuzzer binaries: only in the fuzz build (make fuzz: BUILD=build/fuzz, CC=clang,
# CFLAGS with -fsanitize=fuzzer-no-link and -DFUZZ_LIBFUZZER).
FUZZ_BINS := $(patsubst %,$(BIN)/fuzz_%,$(FUZZ_NAMES))
$(BIN)/fuzz_%: $(OBJ)/tests/fuzz/fuzz_%.o $(FUZZ_LIBS)
	@mkdir -p $(@D) && echo "  LD      $@" && $(CC) $(CFLAGS) -fsanitize=fuzzer $(LDFLAGS) -o $@ $^ $(FUZZ_LDLIBS) $(LDLIBS)
fuzz-bins: $(FUZZ_BINS)
.PHONY: fuzz-bins
