# contour: the ISO 230-4 circular test of an X-Y table (contour/circle.h,
# docs/contour.md). Pure computation on libcommon's error messages; json.c needs
# jansson (a program that does not call circ_*_json does not link it).
CONTOUR_SRC := $(wildcard contour/*.c)
$(LIB)/libcontour.a: $(call objs,$(CONTOUR_SRC))
	$(archive)
CONTOUR_LIBS := $(LIB)/libcontour.a $(LIB)/libcommon.a
CONTOUR_LDLIBS := $(LIBS_JSON)
