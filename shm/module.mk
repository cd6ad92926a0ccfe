SHM_SRC := shm/seg.c shm/wait.c shm/ring.c shm/clock.c shm/ckpt.c
$(LIB)/libshm.a: $(call objs,$(SHM_SRC))
	$(archive)
