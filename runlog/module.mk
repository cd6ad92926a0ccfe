# runlog: the run.lcm format's reader (runlog/runlog.h): strict, with its own parser,
# for hil run's summary, log export, replay, the doctor and the scope.
RUNLOG_SRC := runlog/runlog.c
$(LIB)/librunlog.a: $(call objs,$(RUNLOG_SRC))
	$(archive)
