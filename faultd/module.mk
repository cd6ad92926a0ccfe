# faultd: fault injection. The logic is libfaults.a.
FAULTS_SRC := faultd/faults.c faultd/faultcmd.c
$(LIB)/libfaults.a: $(call objs,$(FAULTS_SRC))
	$(archive)

BINS += $(BIN)/faultd
$(BIN)/faultd: $(call objs,faultd/main.c) $(LIB)/libstages.a $(LIB)/libfaults.a $(LIB)/libfaultmsg.a $(NODE_LIBS)
	$(link)
$(BIN)/faultd: LDLIBS += $(NODE_LDLIBS)
