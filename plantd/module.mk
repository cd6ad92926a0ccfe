BINS += $(BIN)/plantd
$(BIN)/plantd: $(call objs,plantd/main.c) $(LIB)/libstages.a $(NODE_LIBS)
	$(link)
$(BIN)/plantd: LDLIBS += $(NODE_LDLIBS)

TESTS += $(BIN)/test_plantd
CHECK_TESTS += $(BIN)/test_plantd
$(BIN)/test_plantd: $(call objs,tests/test_plantd.c) $(LOOP_LIBS) $(NODE_LIBS) | $(BIN)/plantd
	$(link)
$(BIN)/test_plantd: LDLIBS += $(NODE_LDLIBS)
