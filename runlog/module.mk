# runlog: the run.lcm format: its writer (runlog/writer.h, logd's records) and its
# reader (runlog/runlog.h, strict, with its own parser, for hil run's summary, log
# export, replay, the doctor and the scope), side by side.
RUNLOG_SRC := runlog/runlog.c runlog/writer.c
$(LIB)/librunlog.a: $(call objs,$(RUNLOG_SRC))
	$(archive)
