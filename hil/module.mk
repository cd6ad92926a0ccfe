# hil: the front command. Its modules (everything but main.c) form libhil.a, which
# tests link directly.
HIL_SRC := $(filter-out hil/main.c,$(wildcard hil/*.c))
$(LIB)/libhil.a: $(call objs,$(HIL_SRC))
	$(archive)

HIL_LIBS := $(TOP_LIBS) $(LIB)/libcontour.a $(LIB)/libscope.a $(LIB)/libfaults.a $(LIB)/libfaultmsg.a $(LIB)/libctlport.a $(NODE_LIBS) $(LIB)/libctrl.a $(LIB)/libmotion.a
HIL_LDLIBS := $(LIBS_INIH) $(LIBS_GSL) $(LIBS_LWS) $(LIBS_JSON) $(NODE_LDLIBS)

BINS += $(BIN)/hil
$(BIN)/hil: $(call objs,hil/main.c) $(HIL_LIBS)
	$(link)
$(BIN)/hil: LDLIBS += $(HIL_LDLIBS)

# End-to-end tests of the whole bench (they run build/bin/hil and its daemons).
E2E_DEPS := $(BIN)/hil $(BIN)/plantd $(BIN)/faultd $(BIN)/iod $(BIN)/ctrld $(BIN)/logd \
	$(BIN)/rigidd
TESTS += $(BIN)/test_bench
CHECK_TESTS += $(BIN)/test_bench
$(BIN)/test_bench: $(call objs,tests/test_bench.c) $(TOP_LIBS) $(LIB)/libnode.a $(LOOP_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_bench: LDLIBS += $(LIBS_INIH) $(LIBS_LCM) $(LIBS_JSON)
TESTS += $(BIN)/test_paper
$(BIN)/test_paper: $(call objs,tests/test_paper.c) | $(E2E_DEPS)
	$(link)
$(BIN)/test_paper: LDLIBS += $(LIBS_JSON)
TESTS += $(BIN)/test_cli
CHECK_TESTS += $(BIN)/test_cli
$(BIN)/test_cli: $(call objs,tests/test_cli.c) | $(E2E_DEPS)
	$(link)
$(BIN)/test_cli: LDLIBS += $(LIBS_JSON) $(LIBS_LCM)
# LinuxCNC drives the bench (tests/linuxcnc/): needs LinuxCNC and the installed HAL
# component (make test installs it as root).
TESTS += $(BIN)/test_linuxcnc
$(BIN)/test_linuxcnc: $(call objs,tests/test_linuxcnc.c) $(HIL_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_linuxcnc: LDLIBS += $(HIL_LDLIBS)
$(OBJ)/tests/test_linuxcnc.o: CPPFLAGS += -DHIL_LINUXCNC_RTLIB='"$(LINUXCNC_RTLIB)"'
# The run's copy of a LinuxCNC INI, read back with LinuxCNC's inivar.
TESTS += $(BIN)/test_lcncconf
CHECK_TESTS += $(BIN)/test_lcncconf
$(BIN)/test_lcncconf: $(call objs,tests/test_lcncconf.c) $(LIB)/libhil.a $(LIB)/libcommon.a
	$(link)
TESTS += $(BIN)/test_realtime
$(BIN)/test_realtime: $(call objs,tests/test_realtime.c) | $(E2E_DEPS)
	$(link)
$(BIN)/test_realtime: LDLIBS += $(LIBS_JSON)

# The whole bench's speed: build/bench/bench.json.
BENCHES += $(BIN)/bench_bench
$(BIN)/bench_bench: $(call objs,bench/bench_bench.c) $(LOOP_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/bench_bench: LDLIBS += $(LIBS_INIH) $(LIBS_LCM) $(LIBS_JSON)
# Built as the loop it times (HOT_CFLAGS, Makefile), so that the plant alone it sets
# beside the loop is compiled alike.
$(call objs,bench/bench_bench.c): OPT_CFLAGS += $(HOT_CFLAGS)

# The controller, interface and fault logic (libraries, no processes).
TESTS += $(BIN)/test_logic
CHECK_TESTS += $(BIN)/test_logic
$(BIN)/test_logic: $(call objs,tests/test_logic.c) $(LOOP_LIBS)
	$(link)
$(BIN)/test_logic: LDLIBS += $(LIBS_INIH) $(LIBS_LCM)

# The plots' text: names in titles, keys and labels print as written (gnuplot).
TESTS += $(BIN)/test_plot
CHECK_TESTS += $(BIN)/test_plot
$(BIN)/test_plot: $(call objs,tests/test_plot.c) $(HIL_LIBS) $(LIB)/libdoctor.a
	$(link)
$(BIN)/test_plot: LDLIBS += $(HIL_LDLIBS) $(DOCTOR_LIBS) $(DOCTOR_LDLIBS)

# The supervisor with stand-in daemons (the test itself under other names).
TESTS += $(BIN)/test_supervise
CHECK_TESTS += $(BIN)/test_supervise
$(BIN)/test_supervise: $(call objs,tests/test_supervise.c) $(HIL_LIBS)
	$(link)
$(BIN)/test_supervise: LDLIBS += $(HIL_LDLIBS)
# Manual fault commands only from the bench's owner, against other users and raw UDP.
TESTS += $(BIN)/test_faultauth
$(BIN)/test_faultauth: $(call objs,tests/test_faultauth.c) $(HIL_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_faultauth: LDLIBS += $(HIL_LDLIBS)
# A storm of signals against one run (hil run --chaos) and a stopped logd, against an
# undisturbed run. make chaos: a long storm, its seed from the clock (printed).
TESTS += $(BIN)/test_chaos
$(BIN)/test_chaos: $(call objs,tests/test_chaos.c) $(HIL_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_chaos: LDLIBS += $(HIL_LDLIBS)
# Several axes: one-axis logs byte-identical, a circle on two axes, kill -9 of one
# axis's plantd, faults per axis, bad input.
TESTS += $(BIN)/test_axes
$(BIN)/test_axes: $(call objs,tests/test_axes.c) $(LOOP_LIBS) $(HIL_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_axes: LDLIBS += $(HIL_LDLIBS)
# The ISO 230-4 circular test on the bench: the five ballbar signatures against their
# closed forms and the independent simulator, and a clean circle.
TESTS += $(BIN)/test_circle
$(BIN)/test_circle: $(call objs,tests/test_circle.c) $(HIL_LIBS) | $(E2E_DEPS) $(BIN)/indsim
	$(link)
$(BIN)/test_circle: LDLIBS += $(HIL_LDLIBS)
TESTS += tests/test_readme.sh
.PHONY: chaos
chaos: all
	CHAOS_EVENTS=$${CHAOS_EVENTS:-500} CHAOS_DURATION_S=$${CHAOS_DURATION_S:-60} \
	  CHAOS_SEED=$${CHAOS_SEED:-$$(date +%s)} HIL_BUILD=$(BUILD) $(BIN)/test_chaos
# A realtime run of 10 minutes at 10 kHz with the live scope and a page attached: memory,
# descriptors, segments and the overrun rate must not drift (tests/soak/soak.mjs).
.PHONY: soak
soak: all
	HIL_BUILD=$(BUILD) node tests/soak/soak.mjs
