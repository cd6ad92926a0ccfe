# node: what every daemon does around its own work (clock, rings, checkpoints,
# events), the bench topology, and instance creation.
NODE_SRC := node/node.c node/stage.c node/inst.c node/daemon.c node/cli.c
$(LIB)/libnode.a: $(call objs,$(NODE_SRC))
	$(archive)
# The ring table alone: loop/ needs it without the rest of node/.
$(LIB)/libtopo.a: $(call objs,node/topo.c)
	$(archive)

# Every daemon links these, in this order.
NODE_LIBS := $(LIB)/libnode.a $(LIB)/libtopo.a $(LIB)/libscenario.a $(LIB)/libplant.a $(LIB)/libauth.a $(LIB)/libmsg.a $(LIB)/libshm.a $(LIB)/libcommon.a
NODE_LDLIBS := $(LIBS_LCM) $(LIBS_CRYPTO)
NODE_LDLIBS += $(LIBS_INIH)
