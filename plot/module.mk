# plot: the run's plots through gnuplot (plot/plot.h): time plots of a run.lcm and the
# circular test's polar plot.
PLOT_SRC := plot/plot.c plot/plot_polar.c
$(LIB)/libplot.a: $(call objs,$(PLOT_SRC))
	$(archive)
