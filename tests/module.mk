# Tests of the libraries (shm, msg, common). Daemon and end-to-end tests are added
# by the modules they test.

# The floors of scripts/layers.txt against every include.
TESTS += tests/test_layers.sh

# docs/keys.md against the key table it comes from.
TESTS += tests/test_keys.sh
SHM_LIBS := $(LIB)/libshm.a $(LIB)/libcommon.a

TESTS += $(BIN)/test_seg $(BIN)/test_ring
CHECK_TESTS += $(BIN)/test_seg $(BIN)/test_ring
TSAN_TESTS += $(BIN)/test_ring

$(BIN)/test_seg: $(call objs,tests/test_seg.c) $(SHM_LIBS)
	$(link)
$(BIN)/test_ring: $(call objs,tests/test_ring.c) $(SHM_LIBS)
	$(link)

TESTS += $(BIN)/test_clock
CHECK_TESTS += $(BIN)/test_clock
TSAN_TESTS += $(BIN)/test_clock
$(BIN)/test_clock: $(call objs,tests/test_clock.c) $(SHM_LIBS)
	$(link)

TESTS += $(BIN)/stress_clock
CHECK_TESTS += $(BIN)/stress_clock
$(BIN)/stress_clock: $(call objs,tests/stress_clock.c) $(SHM_LIBS)
	$(link)

TESTS += $(BIN)/stress_ring
CHECK_TESTS += $(BIN)/stress_ring
$(BIN)/stress_ring: $(call objs,tests/stress_ring.c) $(SHM_LIBS)
	$(link)

TESTS += $(BIN)/test_halsampler
CHECK_TESTS += $(BIN)/test_halsampler
$(BIN)/test_halsampler: $(call objs,tests/test_halsampler.c) $(LIB)/libcommon.a
	$(link)
$(BIN)/test_halsampler: LDLIBS += $(LIBS_INIH)

# The INI reader against hand-written files: origins, malformed and hostile lines.
TESTS += $(BIN)/test_conf
CHECK_TESTS += $(BIN)/test_conf
$(BIN)/test_conf: $(call objs,tests/test_conf.c) $(LIB)/libcommon.a
	$(link)
$(BIN)/test_conf: LDLIBS += $(LIBS_INIH)

# Named inputs: size limits, what is no regular file, links, other users' files.
TESTS += $(BIN)/test_infile
CHECK_TESTS += $(BIN)/test_infile
$(BIN)/test_infile: $(call objs,tests/test_infile.c) $(LIB)/libcommon.a
	$(link)

# The holder of a flock, against locks that children forked by the test hold.
TESTS += $(BIN)/test_lockinfo
CHECK_TESTS += $(BIN)/test_lockinfo
$(BIN)/test_lockinfo: $(call objs,tests/test_lockinfo.c) $(LIB)/libcommon.a
	$(link)

# harness/json.h reads the bench's JSON with jansson; test_doctor (doctor/module.mk)
# includes it too.
$(BIN)/test_doctor: LDLIBS += $(LIBS_JSON)
