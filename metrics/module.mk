# metrics: summary.json's figures of a run, fed frame by frame: a move's following
# error (metrics/metrics.h; hil run from the log, logd for the live figures, the
# in-process loop) and the contour figures of two axes (metrics/xy.h).
METRICS_SRC := metrics/metrics.c metrics/xy.c
$(LIB)/libmetrics.a: $(call objs,$(METRICS_SRC))
	$(archive)
