# plant: the feed-drive model library (owned by the plant work; see plant/plant.h)
PLANT_SRC := $(wildcard plant/*.c)
$(LIB)/libplant.a: $(call objs,$(PLANT_SRC))
	$(archive)

# ns per substep against a GSL odeiv2 RK4 baseline; writes $(BUILD)/bench/plant.json.
BENCHES += $(BIN)/perf_plant
$(BIN)/perf_plant: $(call objs,perf/perf_plant.c) $(LIB)/libplant.a $(LIB)/libcommon.a
	$(link)
$(BIN)/perf_plant: LDLIBS += $(LIBS_INIH) $(LIBS_GSL) $(LIBS_JSON)
