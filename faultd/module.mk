# faultd: fault injection. The logic is libfaults.a.
FAULTS_SRC := faultd/faults.c faultd/faultcmd.c
$(LIB)/libfaults.a: $(call objs,$(FAULTS_SRC))
	$(archive)

BINS += $(BIN)/faultd
$(BIN)/faultd: $(call objs,faultd/main.c) $(LIB)/libstages.a $(LIB)/libfaults.a $(LIB)/libfaultmsg.a $(NODE_LIBS)
	$(link)
$(BIN)/faultd: LDLIBS += $(NODE_LDLIBS)

# Manual fault commands: the pure logic, no LCM, no processes.
TESTS += $(BIN)/test_faultcmd
CHECK_TESTS += $(BIN)/test_faultcmd
$(BIN)/test_faultcmd: $(call objs,tests/test_faultcmd.c) $(LIB)/libfaults.a $(LIB)/libfaultmsg.a $(NODE_LIBS)
	$(link)
$(BIN)/test_faultcmd: LDLIBS += $(NODE_LDLIBS)
