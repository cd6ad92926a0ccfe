# examples: programs that show how to extend the bench from outside its daemons.
# rigidd: a replacement plant stage (node/stage.h), selected by [bench] plant_daemon.
BINS += $(BIN)/rigidd
$(BIN)/rigidd: $(call objs,examples/rigidd/main.c examples/rigidd/stage.c) $(NODE_LIBS)
	$(link)
$(BIN)/rigidd: LDLIBS += $(NODE_LDLIBS) -lm
