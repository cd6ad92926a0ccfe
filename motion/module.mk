# motion: the trajectories of the NCK, one axis (motion/traj.h) and several
# (motion/path.h), and a path as G-code (motion/gcode.h): a library of
# pure functions of time that ctrld and the metrics link.
MOTION_SRC := motion/path.c motion/gcode.c motion/traj.c
$(LIB)/libmotion.a: $(call objs,$(MOTION_SRC))
	$(archive)
MOTION_LIBS := $(LIB)/libmotion.a $(LIB)/libcommon.a
