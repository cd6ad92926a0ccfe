# logd: the run's log and the live telemetry. The figures use summary.json's metrics
# (libmetrics.a, which needs the trajectory of libmotion.a).
LOGD_SRC := logd/logger.c logd/figures.c
BINS += $(BIN)/logd
$(BIN)/logd: $(call objs,logd/main.c $(LOGD_SRC)) $(LIB)/libmetrics.a $(LIB)/libmotion.a $(NODE_LIBS)
	$(link)
$(BIN)/logd: LDLIBS += $(NODE_LDLIBS) $(LIBS_JSON)

TESTS += $(BIN)/test_logd
CHECK_TESTS += $(BIN)/test_logd
$(BIN)/test_logd: $(call objs,tests/test_logd.c $(LOGD_SRC)) $(LIB)/libmetrics.a $(LIB)/libmotion.a $(NODE_LIBS)
	$(link)
$(BIN)/test_logd: LDLIBS += $(NODE_LDLIBS) $(LIBS_JSON)
