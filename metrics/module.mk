# metrics: summary.json's figures of a run (metrics/metrics.h), fed frame by frame:
# by hil run from the log, by logd for the live figures, by the in-process loop.
METRICS_SRC := metrics/metrics.c
$(LIB)/libmetrics.a: $(call objs,$(METRICS_SRC))
	$(archive)

# The figures from frames made by hand, against what each one means.
TESTS += $(BIN)/test_metrics
CHECK_TESTS += $(BIN)/test_metrics
$(BIN)/test_metrics: $(call objs,tests/test_metrics.c) $(LIB)/libmetrics.a $(LIB)/libmotion.a $(NODE_LIBS)
	$(link)
$(BIN)/test_metrics: LDLIBS += $(NODE_LDLIBS) $(LIBS_JSON)
