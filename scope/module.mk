# scope: hil scope's server (libscope.a): the page protocol and the telemetry it keeps
# (live.c), the run directories (runs.c), a little JSON (json.c), and the network
# (server.c: libwebsockets and LCM). The pages are web/; uPlot comes from npm.
SCOPE_SRC := scope/addr.c scope/json.c scope/live.c scope/runs.c scope/server.c
$(LIB)/libscope.a: $(call objs,$(SCOPE_SRC))
	$(archive)
LIBS_LWS := -lwebsockets
