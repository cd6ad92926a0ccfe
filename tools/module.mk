# Tools that are not part of the bench: the Table 2 calibration of the default gains.
BINS += $(BIN)/calibrate
$(BIN)/calibrate: $(call objs,tools/calibrate.c) $(TOP_LIBS) $(LOOP_LIBS)
	$(link)
$(BIN)/calibrate: LDLIBS += $(LIBS_INIH) $(LIBS_GSL) $(LIBS_LCM) $(LIBS_JSON)
BINS += $(BIN)/paper
$(BIN)/paper: $(call objs,tools/paper.c)
	$(link)
$(BIN)/paper: LDLIBS += $(LIBS_JSON)
