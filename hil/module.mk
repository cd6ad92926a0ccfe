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
$(OBJ)/tests/test_linuxcnc.o: CPPFLAGS += -DHIL_LINUXCNC_RTLIB='"$(LINUXCNC_RTLIB)"'

# The whole bench's speed: build/bench/bench.json.
BENCHES += $(BIN)/perf_loop
$(BIN)/perf_loop: $(call objs,perf/perf_loop.c) $(LOOP_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/perf_loop: LDLIBS += $(LIBS_INIH) $(LIBS_LCM) $(LIBS_JSON)
# Built as the loop it times (HOT_CFLAGS, Makefile), so that the plant alone it sets
# beside the loop is compiled alike.
$(call objs,perf/perf_loop.c): OPT_CFLAGS += $(HOT_CFLAGS)

.PHONY: chaos
chaos: all
	CHAOS_EVENTS=$${CHAOS_EVENTS:-500} CHAOS_DURATION_S=$${CHAOS_DURATION_S:-60} \
	  CHAOS_SEED=$${CHAOS_SEED:-$$(date +%s)} HIL_BUILD=$(BUILD) $(BIN)/test_chaos
# A realtime run of 10 minutes at 10 kHz with the live scope and a page attached: memory,
# descriptors, segments and the overrun rate must not drift (tests/soak/soak.mjs).
.PHONY: soak
soak: all
	HIL_BUILD=$(BUILD) node tests/soak/soak.mjs
