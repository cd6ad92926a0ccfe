# plant: the feed-drive model library (owned by the plant work; see plant/plant.h)
PLANT_SRC := $(wildcard plant/*.c)
$(LIB)/libplant.a: $(call objs,$(PLANT_SRC))
	$(archive)

# ns per substep against a GSL odeiv2 RK4 baseline; writes $(BUILD)/bench/plant.json.
BENCHES += $(BIN)/bench_plant
$(BIN)/bench_plant: $(call objs,bench/bench_plant.c) $(LIB)/libplant.a $(LIB)/libcommon.a
	$(link)
$(BIN)/bench_plant: LDLIBS += $(LIBS_INIH) $(LIBS_GSL) $(LIBS_JSON)
