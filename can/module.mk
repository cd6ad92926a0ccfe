# can: the CAN frame layer (pure, can/canopen.h) and the SocketCAN socket
# (can/canif.h), shared by the bench's and the controller's socketcan drivers.
CAN_SRC := can/canopen.c can/canif.c
$(LIB)/libcan.a: $(call objs,$(CAN_SRC))
	$(archive)
