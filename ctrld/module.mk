# ctrld: the reference controller. Its loops are libctrl.a (the trajectory is motion/traj.h, libmotion.a); its
# drivers libctrldrv.a (socketcan uses the CAN frame layer of iod/, libcan.a).
CTRL_SRC := ctrld/ctrl.c
$(LIB)/libctrl.a: $(call objs,$(CTRL_SRC))
	$(archive)
CTRLDRV_SRC := ctrld/driver.c ctrld/driver_socketcan.c ctrld/driver_lcm.c
$(LIB)/libctrldrv.a: $(call objs,$(CTRLDRV_SRC))
	$(archive)

BINS += $(BIN)/ctrld
$(BIN)/ctrld: $(call objs,ctrld/main.c) $(LIB)/libctrldrv.a $(LIB)/libstages.a $(LIB)/libctrl.a $(LIB)/libmotion.a $(LIB)/libcan.a $(NODE_LIBS)
	$(link)
$(BIN)/ctrld: LDLIBS += $(NODE_LDLIBS)
