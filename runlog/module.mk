# runlog: the run.lcm format's reader (runlog/runlog.h): strict, with its own parser,
# for hil run's summary, log export, replay, the doctor and the scope.
RUNLOG_SRC := runlog/runlog.c
$(LIB)/librunlog.a: $(call objs,$(RUNLOG_SRC))
	$(archive)

# The run-log reader against logs written by LCM's own writer, intact and damaged.
TESTS += $(BIN)/test_runlog
CHECK_TESTS += $(BIN)/test_runlog
$(BIN)/test_runlog: $(call objs,tests/test_runlog.c) $(LIB)/librunlog.a $(LIB)/libmsg.a $(LIB)/libcommon.a
	$(link)
$(BIN)/test_runlog: LDLIBS += $(LIBS_LCM)
