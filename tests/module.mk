# Every test of the tree, by the module it covers (the libraries first, the command
# last), so that what covers what reads at a glance. tests/can/ (SocketCAN in a VM)
# and tests/fuzz/ (the fuzz targets' corpus replay) register their own suites beside.

# ---- the tree as a whole ----

# The floors of scripts/layers.txt against every include.
TESTS += tests/test_layers.sh

# docs/keys.md against the key table it comes from.
TESTS += tests/test_keys.sh
SHM_LIBS := $(LIB)/libshm.a $(LIB)/libcommon.a

# ---- shm/, msg/, common/ ----
TESTS += $(BIN)/test_seg $(BIN)/test_ring
CHECK_TESTS += $(BIN)/test_seg $(BIN)/test_ring
TSAN_TESTS += $(BIN)/test_ring

$(BIN)/test_seg: $(call objs,tests/test_seg.c) $(SHM_LIBS)
	$(link)
$(BIN)/test_ring: $(call objs,tests/test_ring.c) $(SHM_LIBS)
	$(link)

TESTS += $(BIN)/test_clock
CHECK_TESTS += $(BIN)/test_clock
TSAN_TESTS += $(BIN)/test_clock
$(BIN)/test_clock: $(call objs,tests/test_clock.c) $(SHM_LIBS)
	$(link)

TESTS += $(BIN)/stress_clock
CHECK_TESTS += $(BIN)/stress_clock
$(BIN)/stress_clock: $(call objs,tests/stress_clock.c) $(SHM_LIBS)
	$(link)

TESTS += $(BIN)/stress_ring
CHECK_TESTS += $(BIN)/stress_ring
$(BIN)/stress_ring: $(call objs,tests/stress_ring.c) $(SHM_LIBS)
	$(link)

TESTS += $(BIN)/test_halsampler
CHECK_TESTS += $(BIN)/test_halsampler
$(BIN)/test_halsampler: $(call objs,tests/test_halsampler.c) $(LIB)/libcommon.a
	$(link)
$(BIN)/test_halsampler: LDLIBS += $(LIBS_INIH)

# The INI reader against hand-written files: origins, malformed and hostile lines.
TESTS += $(BIN)/test_conf
CHECK_TESTS += $(BIN)/test_conf
$(BIN)/test_conf: $(call objs,tests/test_conf.c) $(LIB)/libcommon.a
	$(link)
$(BIN)/test_conf: LDLIBS += $(LIBS_INIH)

# Named inputs: size limits, what is no regular file, links, other users' files.
TESTS += $(BIN)/test_infile
CHECK_TESTS += $(BIN)/test_infile
$(BIN)/test_infile: $(call objs,tests/test_infile.c) $(LIB)/libcommon.a
	$(link)

# The holder of a flock, against locks that children forked by the test hold.
TESTS += $(BIN)/test_lockinfo
CHECK_TESTS += $(BIN)/test_lockinfo
$(BIN)/test_lockinfo: $(call objs,tests/test_lockinfo.c) $(LIB)/libcommon.a
	$(link)

# harness/json.h reads the bench's JSON with jansson; test_doctor (doctor/module.mk)
# includes it too.
$(BIN)/test_doctor: LDLIBS += $(LIBS_JSON)

# ---- node/: the layer every daemon stands on ----
# node/ against what node/topo.h, node/inst.h and node/node.h promise, with the test
# standing in for the bench and its daemons (no daemon started).
TESTS += $(BIN)/test_node
CHECK_TESTS += $(BIN)/test_node
$(BIN)/test_node: $(call objs,tests/test_node.c) $(NODE_LIBS)
	$(link)
$(BIN)/test_node: LDLIBS += $(NODE_LDLIBS)

# ---- motion/: trajectories and paths ----
# Its geometry and profile against closed forms, numerical derivatives and brute force.
TESTS += $(BIN)/test_path
CHECK_TESTS += $(BIN)/test_path
$(BIN)/test_path: $(call objs,tests/test_path.c) $(MOTION_LIBS)
	$(link)

# ---- plant/: the model ----
# Physics and params tests; the friction test writes its CSV and Fig. 3 plot into
# $HIL_TEST_OUT (default build/test-out/plant/).
TESTS += $(BIN)/test_plant
CHECK_TESTS += $(BIN)/test_plant
$(BIN)/test_plant: $(call objs,tests/test_plant.c) $(LIB)/libplant.a $(LIB)/libcommon.a
	$(link)
$(BIN)/test_plant: LDLIBS += $(LIBS_INIH)

# ---- plantd/: the plant daemon ----
TESTS += $(BIN)/test_plantd
CHECK_TESTS += $(BIN)/test_plantd
$(BIN)/test_plantd: $(call objs,tests/test_plantd.c) $(LOOP_LIBS) $(NODE_LIBS) | $(BIN)/plantd
	$(link)
$(BIN)/test_plantd: LDLIBS += $(NODE_LDLIBS)

# ---- faultd/: fault injection ----
# Manual fault commands: the pure logic, no LCM, no processes.
TESTS += $(BIN)/test_faultcmd
CHECK_TESTS += $(BIN)/test_faultcmd
$(BIN)/test_faultcmd: $(call objs,tests/test_faultcmd.c) $(LIB)/libfaults.a $(LIB)/libfaultmsg.a $(NODE_LIBS)
	$(link)
$(BIN)/test_faultcmd: LDLIBS += $(NODE_LDLIBS)

# ---- can/: the CAN frame layer ----
# The frame layer's unit tests (no CAN needed).
TESTS += $(BIN)/test_canopen
CHECK_TESTS += $(BIN)/test_canopen
$(BIN)/test_canopen: $(call objs,tests/test_canopen.c) $(LIB)/libcan.a $(LIB)/libiod.a
	$(link)

# ---- iod/: the bench's I/O and its drivers ----
# The LCM drivers end to end over UDP multicast (runs build/bin/hil and its daemons).
TESTS += $(BIN)/test_lcm_driver
$(BIN)/test_lcm_driver: $(call objs,tests/test_lcm_driver.c) $(LIB)/libmsg.a $(LIB)/libcommon.a | $(BIN)/hil $(BIN)/plantd $(BIN)/faultd $(BIN)/iod $(BIN)/ctrld $(BIN)/logd
	$(link)
$(BIN)/test_lcm_driver: LDLIBS += $(LIBS_LCM)

# ---- ctlport/ and linuxcnc/: a foreign controller ----
# ctlport against a bench the test stands in for (no LinuxCNC needed).
TESTS += $(BIN)/test_ctlport
CHECK_TESTS += $(BIN)/test_ctlport
$(BIN)/test_ctlport: $(call objs,tests/test_ctlport.c) $(LIB)/libctlport.a $(NODE_LIBS)
	$(link)
$(BIN)/test_ctlport: LDLIBS += $(NODE_LDLIBS) -lm

# ---- logd/: the log ----
TESTS += $(BIN)/test_logd
CHECK_TESTS += $(BIN)/test_logd
$(BIN)/test_logd: $(call objs,tests/test_logd.c $(LOGD_SRC)) $(LIB)/libmetrics.a $(LIB)/librunlog.a $(LIB)/libmotion.a $(NODE_LIBS)
	$(link)
$(BIN)/test_logd: LDLIBS += $(NODE_LDLIBS) $(LIBS_JSON)

# ---- runlog/: the run.lcm reader ----
# The run-log reader against logs written by LCM's own writer, intact and damaged.
TESTS += $(BIN)/test_runlog
CHECK_TESTS += $(BIN)/test_runlog
$(BIN)/test_runlog: $(call objs,tests/test_runlog.c) $(LIB)/librunlog.a $(LIB)/libmsg.a $(LIB)/libcommon.a
	$(link)
$(BIN)/test_runlog: LDLIBS += $(LIBS_LCM)

# ---- rundir/: run directories ----
# Results directories: claims, links, rival claimers, outputs that are inputs.
TESTS += $(BIN)/test_outdir
CHECK_TESTS += $(BIN)/test_outdir
$(BIN)/test_outdir: $(call objs,tests/test_outdir.c) $(LIB)/librundir.a $(LIB)/libscenario.a \
	$(LIB)/libplant.a $(LIB)/libshm.a $(LIB)/libcommon.a
	$(link)
$(BIN)/test_outdir: LDLIBS += $(LIBS_INIH)

# ---- metrics/: summary.json's figures ----
# The figures from frames made by hand, against what each one means.
TESTS += $(BIN)/test_metrics
CHECK_TESTS += $(BIN)/test_metrics
$(BIN)/test_metrics: $(call objs,tests/test_metrics.c) $(LIB)/libmetrics.a $(LIB)/libmotion.a $(NODE_LIBS)
	$(link)
$(BIN)/test_metrics: LDLIBS += $(NODE_LDLIBS) $(LIBS_JSON)

# ---- contour/: the circular test ----
# Against closed forms and a brute-force minimum zone on synthetic paths, and the
# polar plot (plot/plot_polar.c with what it needs) into $HIL_TEST_OUT
# (default build/test-out/contour/); a few seconds.
TESTS += $(BIN)/test_contour
CHECK_TESTS += $(BIN)/test_contour
$(BIN)/test_contour: $(call objs,tests/test_contour.c plot/plot_polar.c plot/plot.c rundir/outdir.c) \
	$(CONTOUR_LIBS)
	$(link)
$(BIN)/test_contour: LDLIBS += $(CONTOUR_LDLIBS) $(LIBS_INIH)

# ---- doctor/: hil doctor and its evaluation rig ----
# Its physics against closed-form results (a few seconds).
TESTS += $(BIN)/test_indsim
CHECK_TESTS += $(BIN)/test_indsim
$(BIN)/test_indsim: $(call objs,tests/test_indsim.c) $(INDSIM_LIBS)
	$(link)
$(BIN)/test_indsim: LDLIBS += $(INDSIM_LDLIBS)
# make test: a representative subset of both simulators' matrices (clean data, backlash,
# delay, cogging, a motor effect, a bench log, a refit, 1 kHz with one sensor and
# jittered timestamps, the CSV errors), about two minutes.
TESTS += $(BIN)/test_doctor
CHECK_TESTS += $(BIN)/test_doctor
$(BIN)/test_doctor: $(call objs,tests/test_doctor.c) $(LIB)/libindsim.a $(DOCGEN_LIBS) | $(BIN)/hil
	$(link)
$(BIN)/test_doctor: LDLIBS += $(DOCGEN_LDLIBS)

# ---- scope/: the live scope ----
TESTS += $(BIN)/test_scope_logic
CHECK_TESTS += $(BIN)/test_scope_logic
$(BIN)/test_scope_logic: $(call objs,tests/test_scope_logic.c) $(LIB)/libscope.a $(LIB)/libfaults.a $(LIB)/libfaultmsg.a $(NODE_LIBS)
	$(link)
$(BIN)/test_scope_logic: LDLIBS += $(LIBS_LWS) $(NODE_LDLIBS)
# The page in a headless chromium during real bench runs (needs the whole bench).
TESTS += tests/scope/test_scope.sh

# ---- campaign/: the campaign engine ----
# Campaigns end to end: --jobs, a one-node Slurm (tests/slurm/cluster.sh), resuming,
# retries, bench against inproc.
TESTS += $(BIN)/test_campaign
CHECK_TESTS += $(BIN)/test_campaign
$(BIN)/test_campaign: $(call objs,tests/test_campaign.c) $(TOP_LIBS) $(LOOP_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_campaign: LDLIBS += $(LOOP_LIBS) $(LIBS_INIH) $(LIBS_LCM) $(LIBS_JSON)

# ---- hil/: the command, end to end ----
TESTS += $(BIN)/test_e2e
CHECK_TESTS += $(BIN)/test_e2e
$(BIN)/test_e2e: $(call objs,tests/test_e2e.c) $(TOP_LIBS) $(LIB)/libnode.a $(LOOP_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_e2e: LDLIBS += $(LIBS_INIH) $(LIBS_LCM) $(LIBS_JSON)
# The paper's tables and figures on the bench, against the paper's numbers.
TESTS += $(BIN)/test_paper
$(BIN)/test_paper: $(call objs,tests/test_paper.c) | $(E2E_DEPS)
	$(link)
$(BIN)/test_paper: LDLIBS += $(LIBS_JSON)
# hil's commands on bad input: refused, named, nothing started.
TESTS += $(BIN)/test_cli
CHECK_TESTS += $(BIN)/test_cli
$(BIN)/test_cli: $(call objs,tests/test_cli.c) | $(E2E_DEPS)
	$(link)
$(BIN)/test_cli: LDLIBS += $(LIBS_JSON) $(LIBS_LCM)
# LinuxCNC drives the bench (tests/linuxcnc/): needs LinuxCNC and the installed HAL
# component (make test installs it as root).
TESTS += $(BIN)/test_linuxcnc
$(BIN)/test_linuxcnc: $(call objs,tests/test_linuxcnc.c) $(HIL_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_linuxcnc: LDLIBS += $(HIL_LDLIBS)
# The run's copy of a LinuxCNC INI, read back with LinuxCNC's inivar.
TESTS += $(BIN)/test_lcncconf
CHECK_TESTS += $(BIN)/test_lcncconf
$(BIN)/test_lcncconf: $(call objs,tests/test_lcncconf.c) $(LIB)/libhil.a $(LIB)/libcommon.a
	$(link)
# Realtime mode: overruns counted, the exchange measured.
TESTS += $(BIN)/test_realtime
$(BIN)/test_realtime: $(call objs,tests/test_realtime.c) | $(E2E_DEPS)
	$(link)
$(BIN)/test_realtime: LDLIBS += $(LIBS_JSON)
# The controller, interface and fault logic (libraries, no processes).
TESTS += $(BIN)/test_logic
CHECK_TESTS += $(BIN)/test_logic
$(BIN)/test_logic: $(call objs,tests/test_logic.c) $(LOOP_LIBS)
	$(link)
$(BIN)/test_logic: LDLIBS += $(LIBS_INIH) $(LIBS_LCM)
# The plots' text: names in titles, keys and labels print as written (gnuplot).
TESTS += $(BIN)/test_plot
CHECK_TESTS += $(BIN)/test_plot
$(BIN)/test_plot: $(call objs,tests/test_plot.c) $(HIL_LIBS) $(LIB)/libdoctor.a
	$(link)
$(BIN)/test_plot: LDLIBS += $(HIL_LDLIBS) $(DOCTOR_LIBS) $(DOCTOR_LDLIBS)
# The supervisor with stand-in daemons (the test itself under other names).
TESTS += $(BIN)/test_supervise
CHECK_TESTS += $(BIN)/test_supervise
$(BIN)/test_supervise: $(call objs,tests/test_supervise.c) $(HIL_LIBS)
	$(link)
$(BIN)/test_supervise: LDLIBS += $(HIL_LDLIBS)
# Manual fault commands only from the bench's owner, against other users and raw UDP.
TESTS += $(BIN)/test_faultauth
$(BIN)/test_faultauth: $(call objs,tests/test_faultauth.c) $(HIL_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_faultauth: LDLIBS += $(HIL_LDLIBS)
# A storm of signals against one run (hil run --chaos) and a stopped logd, against an
# undisturbed run. make chaos: a long storm, its seed from the clock (printed).
TESTS += $(BIN)/test_chaos
$(BIN)/test_chaos: $(call objs,tests/test_chaos.c) $(HIL_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_chaos: LDLIBS += $(HIL_LDLIBS)
# Several axes: one-axis logs byte-identical, a circle on two axes, kill -9 of one
# axis's plantd, faults per axis, bad input.
TESTS += $(BIN)/test_axes
$(BIN)/test_axes: $(call objs,tests/test_axes.c) $(LOOP_LIBS) $(HIL_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/test_axes: LDLIBS += $(HIL_LDLIBS)
# The ISO 230-4 circular test on the bench: the five ballbar signatures against their
# closed forms and the independent simulator, and a clean circle.
TESTS += $(BIN)/test_circle
$(BIN)/test_circle: $(call objs,tests/test_circle.c) $(HIL_LIBS) | $(E2E_DEPS) $(BIN)/indsim
	$(link)
$(BIN)/test_circle: LDLIBS += $(HIL_LDLIBS)
# The README's quick start, run as it is written.
TESTS += tests/test_readme.sh
