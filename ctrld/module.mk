# ctrld: the reference controller. Its logic (trajectory, loops) is libctrl.a.
CTRL_SRC := ctrld/traj.c ctrld/ctrl.c
$(LIB)/libctrl.a: $(call objs,$(CTRL_SRC))
	$(archive)
