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
