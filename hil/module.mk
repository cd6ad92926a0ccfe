# hil: the front command. Its modules (everything but main.c) form libhil.a, which
# tests link directly.
HIL_SRC := $(filter-out hil/main.c,$(wildcard hil/*.c))
$(LIB)/libhil.a: $(call objs,$(HIL_SRC))
	$(archive)

HIL_LIBS := $(LIB)/libhil.a $(NODE_LIBS) $(LIB)/libctrl.a
HIL_LDLIBS := $(LIBS_INIH) $(LIBS_GSL) $(NODE_LDLIBS)

BINS += $(BIN)/hil
$(BIN)/hil: $(call objs,hil/main.c) $(HIL_LIBS)
	$(link)
$(BIN)/hil: LDLIBS += $(HIL_LDLIBS)
