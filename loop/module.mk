# loop: the whole bench in one process (baseline, calibration, data generator).
LOOP_SRC := loop/loop.c
$(LIB)/libloop.a: $(call objs,$(LOOP_SRC))
	$(archive)
# Everything an in-process run needs, in link order.
LOOP_LIBS := $(LIB)/libloop.a $(LIB)/libctrl.a $(LIB)/libfaults.a $(LIB)/libiod.a \
	$(LIB)/libscenario.a $(LIB)/libplant.a $(LIB)/libmsg.a $(LIB)/libshm.a $(LIB)/libcommon.a
