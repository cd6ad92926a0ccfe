# rundir: a run directory claimed for one command (rundir/outdir.h: locked, the user's
# own, new or marked as ours) and the resolved scenario written into it
# (rundir/resolved.h), for hil's commands and the campaign engine alike.
RUNDIR_SRC := rundir/outdir.c rundir/resolved.c
$(LIB)/librundir.a: $(call objs,$(RUNDIR_SRC))
	$(archive)

# Results directories: claims, links, rival claimers, outputs that are inputs.
TESTS += $(BIN)/test_outdir
CHECK_TESTS += $(BIN)/test_outdir
$(BIN)/test_outdir: $(call objs,tests/test_outdir.c) $(LIB)/librundir.a $(LIB)/libscenario.a \
	$(LIB)/libplant.a $(LIB)/libshm.a $(LIB)/libcommon.a
	$(link)
$(BIN)/test_outdir: LDLIBS += $(LIBS_INIH)
