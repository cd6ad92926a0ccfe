# rundir: a run directory claimed for one command (rundir/outdir.h: locked, the user's
# own, new or marked as ours) and the resolved scenario written into it
# (rundir/resolved.h), for hil's commands and the campaign engine alike.
RUNDIR_SRC := rundir/outdir.c rundir/resolved.c
$(LIB)/librundir.a: $(call objs,$(RUNDIR_SRC))
	$(archive)
