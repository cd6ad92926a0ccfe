BINS += $(BIN)/plantd
$(BIN)/plantd: $(call objs,plantd/main.c) $(LIB)/libstages.a $(NODE_LIBS)
	$(link)
$(BIN)/plantd: LDLIBS += $(NODE_LDLIBS)
