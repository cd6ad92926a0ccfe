# linuxcnc: LinuxCNC as the controller under test. hilbench.so is its HAL component of
# the bench (linuxcnc/hilbench.c on ctlport/), built with LinuxCNC's own Makefile.modinc
# (linuxcnc/Makefile.rt) when LinuxCNC's development files are installed. LinuxCNC
# loads realtime modules only from its module directory: `make install-linuxcnc` (as
# root; make test does it) copies the build there, and hil run refuses an installed
# module that is not this build. configs/ holds the machine configuration hil run
# starts LinuxCNC on; hil-display and hil-gcode-check are its headless front end and
# the program check (Python with LinuxCNC's own modules).
LINUXCNC_MODINC ?= /usr/share/linuxcnc/Makefile.modinc
LINUXCNC_RTLIB ?= /usr/lib/linuxcnc/modules
HB_DIR := $(BUILD)/linuxcnc
HB_SO := $(HB_DIR)/hilbench.so
HB_SRC := linuxcnc/hilbench.c ctlport/ctlport.c node/node.c node/topo.c $(SHM_SRC) \
	common/err.c common/timeutil.c common/lockinfo.c msg/msg.c
HB_GEN := $(notdir $(MSG_GEN_C))

CTLPORT_SRC := ctlport/ctlport.c
$(LIB)/libctlport.a: $(call objs,$(CTLPORT_SRC))
	$(archive)

.PHONY: install-linuxcnc
ifneq ($(wildcard $(LINUXCNC_MODINC)),)
all: $(HB_SO)
$(HB_SO): $(HB_SRC) $(GEN)/.stamp linuxcnc/Makefile.rt linuxcnc/module.mk $(wildcard ctlport/*.h node/*.h shm/*.h common/*.h msg/*.h)
	@mkdir -p $(addprefix $(HB_DIR)/,$(sort $(dir $(HB_SRC))))
	@echo "  MODINC  $@"
	@$(MAKE) -s --no-print-directory -C $(HB_DIR) -f $(CURDIR)/linuxcnc/Makefile.rt \
	  SRCROOT=$(CURDIR) GEN=$(abspath $(GEN)) MODINC=$(LINUXCNC_MODINC) \
	  SRCS="$(HB_SRC) $(HB_GEN)" modules >$(HB_DIR)/build.log 2>&1 || { cat $(HB_DIR)/build.log; exit 1; }
	@grep -i warning $(HB_DIR)/build.log || true

# LinuxCNC's module directory is root's: as root this installs; otherwise it says how.
install-linuxcnc: $(HB_SO)
	@if cmp -s $(HB_SO) $(LINUXCNC_RTLIB)/hilbench.so; then :; \
	elif [ "$$(id -u)" -eq 0 ]; then install -m 644 $(HB_SO) $(LINUXCNC_RTLIB)/hilbench.so && \
	  echo "  INSTALL $(LINUXCNC_RTLIB)/hilbench.so"; \
	else echo "make install-linuxcnc: LinuxCNC loads modules only from $(LINUXCNC_RTLIB);" \
	  "install this build there as root: sudo make install-linuxcnc"; exit 1; fi
else
install-linuxcnc:
	@echo "make install-linuxcnc: LinuxCNC's development files are missing ($(LINUXCNC_MODINC)):" \
	  "sudo apt-get install linuxcnc-uspace linuxcnc-uspace-dev"; exit 1
endif

# hil run compares the module LinuxCNC would load with this build.
$(OBJ)/hil/linuxcnc.o: CPPFLAGS += -DHIL_LINUXCNC_RTLIB='"$(LINUXCNC_RTLIB)"'
