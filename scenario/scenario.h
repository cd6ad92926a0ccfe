/* scenario: a bench scenario file, resolved (docs/architecture.md, "Scenarios and
 * parameters").
 *
 * Sections: [bench] (mode, rates, duration, seed, waiting), [plant] (params file and
 * overrides of any params key), [iod] (driver and its options, ADC and encoder
 * interface), [controller] (the reference controller: loop, gains, servo period,
 * following-error limit, driver; or kind = linuxcnc: LinuxCNC is the controller), [motion]
 * (the trajectory, or the G-code program LinuxCNC runs), any number of [fault.NAME]
 * sections (kind, start_s, end_s and the kind's numbers), and with LinuxCNC its
 * [linuxcnc] settings and [linuxcnc.SECTION] overrides of its INI file.
 *
 * `hil run` loads the file, applies `--set section.key=value` overrides, and checks
 * everything before any daemon starts: unknown keys, bad numbers and impossible
 * combinations (plant_hz not a multiple of frame_hz, a delay that is not a whole
 * number of frames, a motion that leaves the stroke, ...) are errors that name file,
 * line and key. The resolved scenario (every value, defaults included, each with where
 * it came from) is written into the run directory; each daemon reads that file with
 * the same code, so all of them see the same numbers.
 *
 *     struct scenario s;
 *     if (scenario_load(&s, "scenarios/default.ini", sets, nsets, &e) < 0) die(e.msg);
 *     ... s.bench.frame_hz, s.ctrl.kp, s.faults[i] ...
 *     scenario_write(&s, f);
 *     scenario_free(&s);
 */
#ifndef HIL_SCENARIO_SCENARIO_H
#define HIL_SCENARIO_SCENARIO_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "common/conf.h"
#include "common/err.h"
#include "plant/plant.h"
#include "shm/wait.h"

#define SCEN_MAX_FAULTS 16
/* Axes of one bench (docs/architecture.md, "Axes"): the first one's rings keep the
 * one-axis names, so a scenario without [axis.*] sections is today's bench. */
#define SCEN_MAX_AXES 3
/* Names an axis may have, in the order the bench numbers them. */
#define SCEN_AXIS_NAMES "xyz"
/* The longest feedback delay faultd's delay line holds, in frames (204.7 ms at the
 * default 10 kHz); a longer delay_ms is refused when the scenario is loaded. */
#define SCEN_DELAY_MAX_FRAMES 2047

enum scen_mode { SCEN_LOCKSTEP = 1, SCEN_REALTIME = 2 };
enum scen_driver { SCEN_DRV_SHMWIRE, SCEN_DRV_SOCKETCAN, SCEN_DRV_LCM };
enum scen_loop { SCEN_LOOP_SEMI, SCEN_LOOP_FULL };
enum scen_profile {
    SCEN_PROFILE_NONE,
    SCEN_PROFILE_STEP,
    SCEN_PROFILE_RECIPROCAL,
    SCEN_PROFILE_SINE,
    SCEN_PROFILE_GCODE, /* a G-code program that LinuxCNC runs ([controller] kind = linuxcnc) */
    /* Paths of two axes (motion/path.h), interpolated by ctrld: */
    SCEN_PROFILE_CIRCLE, /* the ISO 230-4 circular test: lead-in, circle(s), lead-out */
    SCEN_PROFILE_LINE,   /* a straight move by dx, dy */
    SCEN_PROFILE_SQUARE, /* a square with sharp corners (an exact stop at each) */
};
enum scen_direction { SCEN_DIR_CW, SCEN_DIR_CCW, SCEN_DIR_BOTH };
/* Who takes the controller's place (node/topo.h). */
enum scen_ctrl_kind { SCEN_CTRL_CTRLD, SCEN_CTRL_LINUXCNC };
enum scen_fault_kind {
    SCEN_FAULT_COLLISION,    /* drive force zero (paper Fig. 7a) */
    SCEN_FAULT_SATURATION,   /* drive command limited to +-limit_v */
    SCEN_FAULT_ENCODER_LOSS, /* encoder signals lost: the counters stop (Fig. 7b) */
    SCEN_FAULT_DELAY,        /* feedback delayed by delay_ms (Fig. 10) */
    SCEN_FAULT_NOISE,        /* Gaussian noise of sigma_m on the feedback */
    SCEN_FAULT_DROPOUT,      /* each frame's feedback lost with probability p: held */
    SCEN_FAULT_STUCK,        /* feedback stuck at its value when the fault starts */
};
enum scen_channel { SCEN_CH_MOTOR = 1, SCEN_CH_SCALE = 2, SCEN_CH_BOTH = 3 };

struct scen_bench {
    enum scen_mode mode;
    uint32_t frame_hz, plant_hz;
    double duration_s;
    uint64_t seed;
    enum shm_wait_kind wait;
    int64_t spin_ns; /* spin-futex's poll before sleeping; -1: auto (scenario_spin_ns) */
    int rt_prio;  /* realtime mode: SCHED_FIFO priority (0: do not ask) */
    bool rt_pin;  /* realtime mode: pin daemons to CPUs */
    bool lookahead; /* hand over a servo cycle at a time (scenario_horizon) */
    /* The program hil run starts as the plant stage: plantd, or a replacement in the
     * same directory that keeps the stage contract (node/stage.h; examples/). */
    char plant_daemon[32];
};

struct scen_iod {
    enum scen_driver driver;
    /* The analog command input (the paper's ADC). */
    double adc_range_v; /* +-range */
    int adc_bits;
    double adc_noise_v; /* Gaussian input noise, RMS */
    /* The encoder outputs: the linear scale as an incremental encoder of enc_res_m
     * (the paper's HIL: 1 um), its quadrature edge rate limited to edge_rate_hz (the
     * paper: 80 kHz, i.e. 80 mm/s); the motor encoder as a serial absolute position
     * (2^20 counts per revolution), not rate-limited. */
    double enc_res_m;
    double edge_rate_hz;
    /* SocketCAN */
    char can_if[16];
    int can_node;
    /* LCM */
    char lcm_url[160];
    bool lcm_auth;   /* LCM messages carry and need the run's MAC (drv/lcmio.h) */
    int hold_frames; /* realtime: frames a missing command is held before the drive is
                        disabled */
};

struct scen_ctrl {
    enum scen_ctrl_kind kind;
    enum scen_driver driver;
    enum scen_loop loop;
    double kp;        /* position loop gain [1/s] */
    double kv;        /* velocity loop gain [V / (m/s)] */
    double ki;        /* velocity loop integral gain [1/s] (u += kv ki int e dt) */
    double kvff;      /* velocity feedforward [-] */
    double kaff;      /* acceleration feedforward [V / (m/s^2)] */
    int servo_frames; /* servo period in frames */
    double fe_limit_m;
    double u_max_v;
    double vel_filter_s; /* first-order filter on the differentiated velocity, 0: none */
};

struct scen_motion {
    enum scen_profile profile;
    double start_s;     /* when the motion starts */
    double step_m;      /* step: size */
    double distance_m;  /* reciprocal: stroke of each move */
    double velocity_mps;
    double accel_time_s; /* Ta: time to reach the velocity */
    double dwell_s;
    int cycles;          /* reciprocal: forward-and-back moves */
    double amplitude_m;  /* sine */
    double period_s;
    /* gcode: the program (resolved path), and how long after each commanded move its
     * following error still counts (the figures are per move, metrics/metrics.h). start_s:
     * the bench time from which LinuxCNC runs it. */
    char gcode[512];
    double settle_s;
    /* circle, line, square: the path's feed and acceleration along it; the circle's
     * radius, direction (both: CW, a dwell of dwell_s, CCW) and revolutions; the
     * line's move; the square's side. Centred on (a circle) or starting from (a line,
     * a square) where the axes start ([plant] x0_m of each). */
    double feed_mm_min;
    double accel_mps2;
    double radius_mm;
    enum scen_direction direction;
    int revolutions;
    double dx_mm, dy_mm;
    double side_mm;
};

/* LinuxCNC as the controller ([linuxcnc] and [linuxcnc.SECTION] of the scenario). */
#define SCEN_LCNC_MAX_SETS 32
struct scen_lcnc {
    char ini[512];     /* its machine configuration (resolved; "": the checkout's
                          linuxcnc/configs/feed-axis/feed-axis.ini) */
    char hal[512];     /* a HAL file of the scenario's, loaded after the configuration's
                          own (a halsampler recording, say); "": none */
    double tail_s;     /* bench time from the program's end to the run's end */
    int nsets;
    struct {
        char section[48], key[48], value[128];
        char origin[300];
    } sets[SCEN_LCNC_MAX_SETS]; /* [linuxcnc.SECTION] KEY = value: overrides of the INI */
};

struct scen_fault {
    char name[48];
    int axis; /* index into scenario.axes ([fault.NAME] axis = y; default the first) */
    enum scen_fault_kind kind;
    double start_s, end_s; /* end_s < 0: until the end of the run */
    enum scen_channel channel;
    double delay_ms;
    double sigma_m;
    double p;
    double limit_v;
};

struct scen_logd {
    /* Decimated live telemetry on LCM (logd/logger.h), which every local user can read
     * (the default LCM URL is the host's multicast): off keeps a bench's motion to
     * itself, and the live scope has nothing to show. */
    bool telemetry;
};

/* One axis of the bench: an [axis.NAME] section, or the one axis of a scenario without
 * any ([plant], [controller] and [iod] then describe it). A stacked X-Y table puts the Y
 * axis under the X axis: Y's mass_kg is then its own carriage plus the whole X axis it
 * carries (docs/architecture.md, "Axes"). */
struct scen_axis {
    char name[8];
    struct plant_params plant; /* [plant] params (or [axis.NAME] params), [plant]'s
                                  overrides, then [axis.NAME]'s */
    char params_path[512];     /* the params file it started from */
    struct scen_ctrl ctrl;     /* [controller], with [axis.NAME]'s gains and limit */
    double enc_res_m;          /* its linear scale at the interface ([iod] enc_res_m) */
    /* The axis's length error: the table moves (1 + e) times what the axis's sensors
     * say (a ball screw's lead error under a semi-closed loop, a scale's under a
     * full-closed one). Geometry that no sensor of the bench sees: it maps the plant's
     * table positions to the table's true X-Y position in the contour figures. */
    double scale_error_ppm;
};

/* The machine's geometry between the axes: Y's squareness to X, positive when Y's
 * positive direction leans towards positive X (the table's true x is x + y * sq). */
struct scen_machine {
    double squareness_urad;
};

struct scenario {
    char path[512];
    struct conf conf; /* the merged entries, for their origins */
    struct scen_bench bench;
    struct plant_params plant;
    char params_path[512]; /* the [plant] params file as resolved */
    struct scen_iod iod;
    struct scen_ctrl ctrl;
    struct scen_motion motion;
    struct scen_lcnc lcnc;
    struct scen_logd logd;
    struct scen_fault faults[SCEN_MAX_FAULTS];
    int nfaults;
    /* axes[0] is [plant], [controller] and [iod] with [axis.<first>]'s overrides, the
     * same as plant, ctrl and iod.enc_res_m above (the one-axis code reads those). */
    int naxes;
    bool axis_sections; /* the axes came from [axis.*] sections */
    struct scen_axis axes[SCEN_MAX_AXES];
    struct scen_machine machine;
};

/* Loads path, applies sets[0..nsets) ("section.key=value"), fills in defaults, checks
 * everything. Returns 0, or negative errno with "file:line: [section] key = 'v': why"
 * (or "--set ...: why"). */
int scenario_load(struct scenario *s, const char *path, char *const *sets, int nsets,
                  struct hb_err *e);

/* The plant parameters of scenario c: its [plant] params file (default
 * params/paper.ini), then the other [plant] keys, then extra's [plant] entries (may be
 * NULL). Marks the [plant] entries used. For daemons that need only the plant. */
int scenario_plant_params(struct conf *c, struct conf *extra, struct plant_params *p,
                          struct hb_err *e);

/* Writes the resolved scenario: every value with its origin. params_file is what to
 * write as [plant] params (the run directory's copy of the resolved parameters).
 * Returns 0 or -EIO. */
int scenario_write(const struct scenario *s, FILE *f, const char *params_file);

/* As scenario_write, with the params file of each axis named: params_files[i] for axis
 * i (params_files[0] is [plant]'s). */
int scenario_write_axes(const struct scenario *s, FILE *f, const char *const *params_files);

/* The params file scenario_write names for axis i of a run whose first axis's is
 * params_file ("params.ini" -> "params.y.ini"); params_file itself for axis 0. */
void scenario_axis_params_file(const struct scenario *s, int i, const char *params_file,
                               char *out, size_t len);

/* How many axes the stages serve: the scenario's, or one for a scenario built by hand
 * (naxes 0: its plant, ctrl and iod are the axis). */
static inline int scenario_naxes(const struct scenario *s)
{
    return s->naxes > 0 ? s->naxes : 1;
}

/* The index of the axis called name, or -1. */
int scenario_axis(const struct scenario *s, const char *name);

/* Whether the profile is a path of two axes (circle, line, square). */
bool scenario_profile_is_path(enum scen_profile p);

/* Ticks of the run: duration_s * frame_hz. */
int64_t scenario_ticks(const struct scenario *s);

/* Frames the bench hands from stage to stage at a time (the clock's horizon,
 * shm/clock.h "Batches"): the servo cycle with [bench] lookahead on and the shmwire
 * driver on both ends, else 1. *why (may be NULL) says what the figure is. The
 * SocketCAN and LCM drivers keep the per-frame way: their messages are paced one
 * SYNC or one frame at a time, and the far end may not be ctrld. */
uint32_t scenario_horizon(const struct scenario *s, const char **why);

/* How long a spin-futex wait polls before it sleeps: [bench] spin_us, or with
 * spin_us = auto (the default) SCEN_SPIN_LOCKSTEP_NS in lockstep and
 * SCEN_SPIN_REALTIME_NS in realtime (and with LinuxCNC, whose servo thread keeps its
 * own period: the bench waits most of each cycle for it). In lockstep the stages of a servo cycle follow
 * one another within tens of microseconds, and on a 2-core machine polling (while
 * yielding) through that gap is cheaper than a futex sleep and wake-up: 4-5x real
 * time against 3x with 5 us (docs/speed.md). In realtime the same polling fills the
 * idle part of every 100 us frame under SCHED_FIFO, and the kernel's realtime
 * throttling then stalls the bench for milliseconds. */
#define SCEN_SPIN_LOCKSTEP_NS 200000
#define SCEN_SPIN_REALTIME_NS 5000
int64_t scenario_spin_ns(const struct scenario *s, bool lockstep);

/* A fault's start and end as ticks (end: INT64_MAX when open-ended). */
int64_t scenario_tick_of(const struct scenario *s, double t_s);

/* The entries of LinuxCNC's INI the bench owns: hil run writes them from the scenario
 * (hil/linuxcnc.c), and a [linuxcnc.SECTION] override of one is refused, naming
 * where the value comes from. realtime_own: the scenario may set it in realtime mode. */
struct scen_lcnc_owned {
    const char *section, *key, *from;
    bool realtime_own;
};
extern const struct scen_lcnc_owned scen_lcnc_owned[];
extern const int scen_nlcnc_owned;

/* Whether an INI section is an owned entry's: "JOINT_N" stands for every joint,
 * JOINT_0, JOINT_1, ... (joint j is the scenario's axis j). */
bool scenario_lcnc_owned_section(const struct scen_lcnc_owned *o, const char *section);

/* The servo cycle [s]: servo_frames frames. */
double scenario_servo_s(const struct scenario *s);

const char *scenario_fault_kind_name(enum scen_fault_kind k);
const char *scenario_driver_name(enum scen_driver d);

void scenario_free(struct scenario *s);

/* Every key a scenario takes, with what it takes, its default and its meaning, as
 * Markdown (docs/keys.md is this; hil run --keys prints it). */
void scenario_keys_write(FILE *f);

#endif
