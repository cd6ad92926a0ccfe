# doctor: the discrepancy workflow (hil doctor). Owned by the doctor work.

# The library: hil doctor's analysis (doctor/doctor.h).
DOCTOR_SRC := $(wildcard doctor/*.c)
$(LIB)/libdoctor.a: $(call objs,$(DOCTOR_SRC))
	$(archive)
DOCTOR_LIBS := $(LIB)/libdoctor.a $(LIB)/libplant.a $(LIB)/libcommon.a
DOCTOR_LDLIBS := $(LIBS_INIH) $(LIBS_GSL) $(LIBS_JSON)

# hil links it (hil/doctor.c is part of libhil.a). The archives go into LDLIBS too,
# after libhil.a on the command line, so that the static link resolves in order.
$(BIN)/hil: $(LIB)/libdoctor.a
$(BIN)/hil: LDLIBS += $(DOCTOR_LIBS) $(DOCTOR_LDLIBS)

# Measured-like data with hidden effects, from the bench itself (tools/eval/), and
# the evaluation's cases.
DOCGEN_SRC := tools/eval/docgen.c tools/eval/cases.c tools/eval/indeval.c
$(LIB)/libdocgen.a: $(call objs,$(DOCGEN_SRC))
	$(archive)
DOCGEN_LIBS := $(LIB)/libdocgen.a $(LIB)/libdoctor.a $(LOOP_LIBS)
DOCGEN_LDLIBS := $(LIBS_INIH) $(LIBS_GSL) $(LIBS_LCM) $(LIBS_JSON)

BINS += $(BIN)/doctor_gen
$(BIN)/doctor_gen: $(call objs,tools/eval/gen_main.c) $(DOCGEN_LIBS)
	$(link)
$(BIN)/doctor_gen: LDLIBS += $(DOCGEN_LDLIBS)

# The evaluation matrix: make doctor-eval writes docs/doctor.md (about 6 minutes).
BINS += $(BIN)/doctor_eval
$(BIN)/doctor_eval: $(call objs,tools/eval/eval.c) $(DOCGEN_LIBS) $(LIB)/libindsim.a
	$(link)
$(BIN)/doctor_eval: LDLIBS += $(DOCGEN_LDLIBS)

doctor-eval: all $(BIN)/doctor_eval
	$(BIN)/doctor_eval --out docs/doctor.md --template tools/eval/doctor.md.in

# An independent source of measured-like records (tools/eval/indsim.h): its own model,
# integrator and controller, none of plant/, loop/ or ctrld/.
INDSIM_SRC := tools/eval/indsim.c
$(LIB)/libindsim.a: $(call objs,$(INDSIM_SRC))
	$(archive)
INDSIM_LIBS := $(LIB)/libindsim.a $(LIB)/libcommon.a
INDSIM_LDLIBS := $(LIBS_INIH) $(LIBS_GSL)

BINS += $(BIN)/indsim
$(BIN)/indsim: $(call objs,tools/eval/indsim_main.c) $(INDSIM_LIBS)
	$(link)
$(BIN)/indsim: LDLIBS += $(INDSIM_LDLIBS)
