BINS += $(BIN)/logd
$(BIN)/logd: $(call objs,logd/main.c) $(NODE_LIBS)
	$(link)
$(BIN)/logd: LDLIBS += $(NODE_LDLIBS)
