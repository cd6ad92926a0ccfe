# scope: hil scope's logic (libscope.a): the page protocol and the telemetry it keeps
# (live.c), the run directories (runs.c), a little JSON (json.c), addresses (addr.c).
SCOPE_SRC := scope/addr.c scope/json.c scope/live.c scope/runs.c
$(LIB)/libscope.a: $(call objs,$(SCOPE_SRC))
	$(archive)

TESTS += $(BIN)/test_scope_logic
CHECK_TESTS += $(BIN)/test_scope_logic
$(BIN)/test_scope_logic: $(call objs,tests/test_scope_logic.c) $(LIB)/libscope.a $(LIB)/libfaults.a $(NODE_LIBS)
	$(link)
$(BIN)/test_scope_logic: LDLIBS += $(NODE_LDLIBS)
