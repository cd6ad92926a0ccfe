# LCM types: lcm-gen -c writes hil_<name>_t.{c,h} into $(GEN). The generated C is
# compiled without our warning flags (it is not ours to fix). The generated files get
# the stamp's time, so that no rule sees them older than it (make -n stays truthful).
MSG_LCM := $(wildcard msg/*.lcm)
MSG_GEN_C := $(patsubst msg/%.lcm,$(GEN)/hil_%_t.c,$(MSG_LCM))

$(GEN)/.stamp: $(MSG_LCM) | $(DEPS_STAMP)
	@mkdir -p $(GEN)
	@echo "  LCMGEN  $(MSG_LCM)"
	@lcm-gen -c --c-cpath $(GEN) --c-hpath $(GEN) $(MSG_LCM)
	@touch $@ && touch -r $@ $(GEN)/hil_*_t.c $(GEN)/hil_*_t.h

$(GEN)/%.c: $(GEN)/.stamp ;
$(GEN)/%.h: $(GEN)/.stamp ;

# make fuzz instruments it too (GEN_CFLAGS), so the fuzzer sees into the decoders.
GEN_CFLAGS ?= -O2 -g -std=c11 -w
$(OBJ)/gen/%.o: $(GEN)/%.c $(GEN)/.stamp
	@mkdir -p $(@D)
	@echo "  CC      $<"
	@$(CC) $(CPPFLAGS) $(GEN_CFLAGS) -c -o $@ $<

MSG_OBJ := $(patsubst $(GEN)/%.c,$(OBJ)/gen/%.o,$(MSG_GEN_C)) $(call objs,msg/msg.c)
$(LIB)/libmsg.a: $(MSG_OBJ)
	$(archive)
# Generated sources are not intermediate files: keep them.
.SECONDARY: $(MSG_GEN_C)

# The MACs of messages that cross LCM (msg/auth.h), on libcrypto: apart from libmsg,
# so that what never crosses LCM (LinuxCNC's HAL component) does not link it.
$(LIB)/libauth.a: $(call objs,msg/auth.c)
	$(archive)

# The manual fault command (msg/faultmsg.h) and its LCM channel (msg/faultlcm.h), which
# hil fault, hil scope and faultd share.
FAULTMSG_SRC := msg/faultmsg.c msg/faultlcm.c
$(LIB)/libfaultmsg.a: $(call objs,$(FAULTMSG_SRC))
	$(archive)
