# logd: the run's log and the live telemetry. The figures use summary.json's metrics
# (libmetrics.a, which needs the trajectory of libmotion.a).
LOGD_SRC := logd/logger.c logd/figures.c
BINS += $(BIN)/logd
$(BIN)/logd: $(call objs,logd/main.c $(LOGD_SRC)) $(LIB)/libmetrics.a $(LIB)/librunlog.a $(LIB)/libmotion.a $(NODE_LIBS)
	$(link)
$(BIN)/logd: LDLIBS += $(NODE_LDLIBS) $(LIBS_JSON)
