# contour: the ISO 230-4 circular test of an X-Y table (contour/circle.h,
# docs/contour.md). Pure computation on libcommon's error messages; json.c needs
# jansson (a program that does not call circ_*_json does not link it).
CONTOUR_SRC := $(wildcard contour/*.c)
$(LIB)/libcontour.a: $(call objs,$(CONTOUR_SRC))
	$(archive)
CONTOUR_LIBS := $(LIB)/libcontour.a $(LIB)/libcommon.a
CONTOUR_LDLIBS := $(LIBS_JSON)

# Against closed forms and a brute-force minimum zone on synthetic paths, and the
# polar plot (plot/plot_polar.c with what it needs) into $HIL_TEST_OUT
# (default build/test-out/contour/); a few seconds.
TESTS += $(BIN)/test_contour
CHECK_TESTS += $(BIN)/test_contour
$(BIN)/test_contour: $(call objs,tests/test_contour.c plot/plot_polar.c plot/plot.c rundir/outdir.c) \
	$(CONTOUR_LIBS)
	$(link)
$(BIN)/test_contour: LDLIBS += $(CONTOUR_LDLIBS) $(LIBS_INIH)
