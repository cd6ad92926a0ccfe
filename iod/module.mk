# iod: the bench's I/O. The interface models are libiod.a, the drivers libioddrv.a.
IOD_SRC := iod/ifmodel.c
$(LIB)/libiod.a: $(call objs,$(IOD_SRC))
	$(archive)
IODDRV_SRC := iod/driver.c iod/driver_socketcan.c iod/driver_lcm.c
$(LIB)/libioddrv.a: $(call objs,$(IODDRV_SRC))
	$(archive)

BINS += $(BIN)/iod
$(BIN)/iod: $(call objs,iod/main.c) $(LIB)/libioddrv.a $(LIB)/libstages.a $(LIB)/libiod.a $(LIB)/libcan.a $(NODE_LIBS)
	$(link)
$(BIN)/iod: LDLIBS += $(NODE_LDLIBS)


# The LCM drivers end to end over UDP multicast (runs build/bin/hil and its daemons).
TESTS += $(BIN)/test_lcm_driver
$(BIN)/test_lcm_driver: $(call objs,tests/test_lcm_driver.c) $(LIB)/libmsg.a $(LIB)/libcommon.a | $(BIN)/hil $(BIN)/plantd $(BIN)/faultd $(BIN)/iod $(BIN)/ctrld $(BIN)/logd
	$(link)
$(BIN)/test_lcm_driver: LDLIBS += $(LIBS_LCM)
