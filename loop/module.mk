# loop: the whole bench in one process (baseline, calibration, data generator).
LOOP_SRC := loop/loop.c
$(LIB)/libloop.a: $(call objs,$(LOOP_SRC))
	$(archive)
# Everything an in-process run needs, in link order.
# The stages (node/stage.h) the daemons run and loop/ chains, with the shmwire
# drivers, which are all loop/ uses.
STAGES_SRC := plantd/stage.c iod/stage.c iod/driver_shmwire.c faultd/stage.c ctrld/stage.c \
	ctrld/driver_shmwire.c
$(LIB)/libstages.a: $(call objs,$(STAGES_SRC))
	$(archive)
LOOP_LIBS := $(LIB)/libloop.a $(LIB)/libstages.a $(LIB)/libctrl.a $(LIB)/libmotion.a $(LIB)/libfaults.a $(LIB)/libfaultmsg.a \
	$(LIB)/libiod.a $(LIB)/libtopo.a $(LIB)/libscenario.a $(LIB)/libplant.a $(LIB)/libmsg.a $(LIB)/libshm.a $(LIB)/libcommon.a
# The hot path of a frame: built at -O3 and for link-time inlining (HOT_CFLAGS, Makefile).
LOOP_HOT_SRC := $(LOOP_SRC) $(STAGES_SRC) ctrld/ctrl.c motion/traj.c iod/ifmodel.c faultd/faults.c \
	plant/model.c
$(call objs,$(LOOP_HOT_SRC)): OPT_CFLAGS += $(HOT_CFLAGS)
