SHM_SRC := shm/seg.c shm/wait.c shm/ring.c shm/clock.c shm/ckpt.c
$(LIB)/libshm.a: $(call objs,$(SHM_SRC))
	$(archive)

# One ring hop between two processes against a raw cache line, a pipe, a UNIX datagram
# socket and LCM udpm, measured in the same run; writes $(BUILD)/bench/ring.json.
BENCHES += $(BIN)/perf_ring
$(BIN)/perf_ring: $(call objs,perf/perf_ring.c) $(LIB)/libshm.a $(LIB)/libcommon.a
	$(link)
$(BIN)/perf_ring: LDLIBS += $(LIBS_LCM) $(LIBS_JSON)
