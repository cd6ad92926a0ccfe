# iod: the bench's I/O. The interface models and drivers are libiod.a.
IOD_SRC := iod/ifmodel.c
$(LIB)/libiod.a: $(call objs,$(IOD_SRC))
	$(archive)
