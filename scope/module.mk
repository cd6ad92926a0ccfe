# scope: hil scope's server (libscope.a): the page protocol and the telemetry it keeps
# (live.c), the run directories (runs.c), a little JSON (json.c), and the network
# (server.c: libwebsockets and LCM). The pages are web/; uPlot comes from npm.
SCOPE_SRC := scope/addr.c scope/json.c scope/live.c scope/runs.c scope/server.c
$(LIB)/libscope.a: $(call objs,$(SCOPE_SRC))
	$(archive)
LIBS_LWS := -lwebsockets

TESTS += $(BIN)/test_scope_logic
CHECK_TESTS += $(BIN)/test_scope_logic
$(BIN)/test_scope_logic: $(call objs,tests/test_scope_logic.c) $(LIB)/libscope.a $(LIB)/libfaults.a $(LIB)/libfaultmsg.a $(NODE_LIBS)
	$(link)
$(BIN)/test_scope_logic: LDLIBS += $(LIBS_LWS) $(NODE_LDLIBS)

# The page in a headless chromium during real bench runs (needs the whole bench).
TESTS += tests/scope/test_scope.sh
