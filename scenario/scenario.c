#include "scenario/scenario.h"

#include <ctype.h>
#include <errno.h>
#include <stdarg.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

/* Stops at the first error: TRY(conf_double(...)). */
#define TRY(x)                                                                                 \
    do {                                                                                       \
        int rc_ = (x);                                                                         \
        if (rc_ < 0)                                                                           \
            return rc_;                                                                        \
    } while (0)

static const char *const modes[] = {"lockstep", "realtime", NULL};
static const char *const drivers[] = {"shmwire", "socketcan", "lcm", NULL};
static const char *const loops[] = {"semi", "full", NULL};
static const char *const profiles[] = {"none", "step", "reciprocal", "sine", "gcode",
                                        "circle", "line", "square", NULL};
static const char *const directions[] = {"cw", "ccw", "both", NULL};
static const char *const ctrl_kinds[] = {"ctrld", "linuxcnc", NULL};
static const char *const kinds[] = {"collision", "saturation", "encoder_loss", "delay",
                                    "noise",     "dropout",    "stuck",        NULL};
static const char *const channels[] = {"", "motor", "scale", "both", NULL};

const char *scenario_fault_kind_name(enum scen_fault_kind k)
{
    return kinds[k];
}

const char *scenario_driver_name(enum scen_driver d)
{
    return drivers[d];
}

/* A message about a value that parsed but is wrong, with where it was set. */
static int bad(struct scenario *s, struct hb_err *e, const char *sec, const char *key,
               const char *fmt, ...) __attribute__((format(printf, 5, 6)));
static int bad(struct scenario *s, struct hb_err *e, const char *sec, const char *key,
               const char *fmt, ...)
{
    char why[300];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    const struct conf_entry *en = conf_find(&s->conf, sec, key);
    if (en)
        return conf_err(e, -EINVAL, en, "%s", why);
    return hb_err_set(e, -EINVAL, "%s: [%s] %s (default): %s", s->path, sec, key, why);
}

/* Typed getters with a range: the value keeps its default when the key is absent.
 * Every number that divides, sizes or counts something in a daemon has one (an
 * enc_res_m of 1e-300 would make the encoder counts overflow int64), wide enough for
 * any axis. */
static int get_d(struct scenario *s, const char *sec, const char *key, double *v, double lo,
                 double hi, struct hb_err *e)
{
    TRY(conf_double(&s->conf, sec, key, v, e));
    if (*v < lo || *v > hi)
        return bad(s, e, sec, key, "must be between %g and %g", lo, hi);
    return 0;
}

static int get_pos(struct scenario *s, const char *sec, const char *key, double *v,
                   struct hb_err *e)
{
    TRY(conf_double(&s->conf, sec, key, v, e));
    if (!(*v > 0))
        return bad(s, e, sec, key, "must be positive");
    return 0;
}

static int get_i(struct scenario *s, const char *sec, const char *key, long *v, long lo,
                 long hi, struct hb_err *e)
{
    TRY(conf_int(&s->conf, sec, key, v, e));
    if (*v < lo || *v > hi)
        return bad(s, e, sec, key, "must be an integer between %ld and %ld", lo, hi);
    return 0;
}

/* One descriptor per key of the fixed sections: defaults, loading with its check,
 * and writing the resolved scenario all come from this table (as plant/params.c does
 * for the plant). What a single key cannot check (plant_hz a multiple of frame_hz,
 * the motion inside the stroke, ...) is in the load_* functions below. */
enum key_type {
    K_ENUM,   /* one of names[] (stored as an int, plus base) */
    K_U32,    /* integer lo .. hi */
    K_INT,
    K_I64,
    K_DOUBLE, /* lo .. hi */
    K_ANY,    /* any number (checked against others later) */
    K_POS,    /* > 0 */
    K_BOOL,   /* on/off */
    K_STR,    /* up to size - 1 characters */
    K_WAIT,   /* spin, spin-futex or futex */
    K_US_AUTO, /* microseconds or "auto" in the file; nanoseconds (int64) in the
                  struct, -1 for auto */
};

/* The motion profiles a key belongs to (0: every one). */
#define ONLY(p) (1u << (p))

struct key {
    const char *section, *name;
    enum key_type type;
    size_t off, size;
    double lo, hi;
    const char *const *names;
    int base;       /* K_ENUM: value of names[0] */
    unsigned when;  /* [motion]: ONLY(profile) mask */
    double def;     /* default of a number, a bool or an enum's index */
    const char *sdef; /* default of a string */
    const char *doc;  /* what it means, in its units: hil run --keys, docs/keys.md */
};

#define OFF(field) offsetof(struct scenario, field), sizeof(((struct scenario *)0)->field)
#define KEY(sec, nm, t, field, lo_, hi_, def_, doc_) \
    {sec, nm, t, OFF(field), lo_, hi_, NULL, 0, 0, def_, NULL, doc_}
#define KENUM(sec, nm, field, names_, base_, def_, doc_) \
    {sec, nm, K_ENUM, OFF(field), 0, 0, names_, base_, 0, def_, NULL, doc_}
#define KSTR(sec, nm, field, def_, doc_) \
    {sec, nm, K_STR, OFF(field), 0, 0, NULL, 0, 0, 0, def_, doc_}
#define PATHS (ONLY(SCEN_PROFILE_CIRCLE) | ONLY(SCEN_PROFILE_LINE) | ONLY(SCEN_PROFILE_SQUARE))
#define KMOT(nm, t, field, lo_, hi_, def_, when_, doc_) \
    {"motion", nm, t, OFF(field), lo_, hi_, NULL, 0, when_, def_, NULL, doc_}

static const struct key keys[] = {
    KENUM("bench", "mode", bench.mode, modes, SCEN_LOCKSTEP, 0,
          "lockstep: the clock releases a tick when every stage finished the last, as fast "
          "as the host allows, deterministic; realtime: a tick is due every 1/frame_hz"),
    KEY("bench", "frame_hz", K_U32, bench.frame_hz, 100, 1000000, 10000,
        "the bench's frame rate [Hz]: the controller's I/O and the rings run at it"),
    KEY("bench", "plant_hz", K_U32, bench.plant_hz, 100, 10000000, 80000,
        "the plant integrator's rate [Hz], a whole multiple of frame_hz"),
    KEY("bench", "duration_s", K_POS, bench.duration_s, 0, 0, 5.0, "bench time of the run [s]"),
    KEY("bench", "seed", K_I64, bench.seed, 0, 9223372036854775807.0, 1,
        "the seed of every random stream (noise, dropouts)"),
    KEY("bench", "wait", K_WAIT, bench.wait, 0, 0, SHM_WAIT_SPIN_FUTEX,
        "how a stage waits for the next tick: spin, spin-futex (poll spin_us, then sleep) or "
        "futex"),
    KEY("bench", "spin_us", K_US_AUTO, bench.spin_ns, 0, 1e6, -1,
        "spin-futex: how long a stage polls before it sleeps [us]; auto: 200 in lockstep, 5 "
        "in realtime"),
    KEY("bench", "rt_prio", K_INT, bench.rt_prio, 0, 99, 50,
        "realtime: the SCHED_FIFO priority of the clock thread and the stages"),
    KEY("bench", "rt_pin", K_BOOL, bench.rt_pin, 0, 0, 1, "realtime: pin the stages to CPUs"),
    KEY("bench", "lookahead", K_BOOL, bench.lookahead, 0, 0, 1,
        "hand the frames of a servo cycle through the chain at once (the log is "
        "byte-identical to off)"),
    KSTR("bench", "plant_daemon", bench.plant_daemon, "plantd",
         "the plant stage's program (another simulator that speaks the stage contract)"),

    KENUM("iod", "driver", iod.driver, drivers, 0, SCEN_DRV_SHMWIRE,
          "the wire between controller and bench: shmwire (shared memory), socketcan or lcm"),
    KEY("iod", "adc_range_v", K_DOUBLE, iod.adc_range_v, 1e-3, 1e3, 10,
        "the ADC's input range, +- [V]"),
    KEY("iod", "adc_bits", K_INT, iod.adc_bits, 8, 24, 16, "the ADC's resolution [bits]"),
    KEY("iod", "adc_noise_v", K_DOUBLE, iod.adc_noise_v, 0, 10, 0,
        "the ADC's input noise, standard deviation [V]"),
    KEY("iod", "enc_res_m", K_DOUBLE, iod.enc_res_m, 1e-10, 1e-3, 1e-6,
        "the linear scale's interface resolution [m per count]"),
    KEY("iod", "edge_rate_hz", K_DOUBLE, iod.edge_rate_hz, 0, 1e9, 80000,
        "the linear scale's quadrature edge rate limit [Hz] (the paper: 80 kHz, 80 mm/s)"),
    KSTR("iod", "can_if", iod.can_if, "can0", "socketcan: the CAN interface"),
    KEY("iod", "can_node", K_INT, iod.can_node, 1, 127, 1,
        "socketcan: the drive's CANopen node id"),
    KSTR("iod", "lcm_url", iod.lcm_url, "udpm://239.255.76.67:7667?ttl=0",
         "lcm: the LCM URL of the I/O channels"),
    KEY("iod", "hold_frames", K_INT, iod.hold_frames, 0, 1000000, 10,
        "socketcan, lcm in realtime: frames a missing command is held before the drive is "
        "disabled"),
    KEY("iod", "lcm_auth", K_BOOL, iod.lcm_auth, 0, 0, 1,
        "lcm: sign and check every I/O message (off for a controller that cannot sign)"),
    KEY("logd", "telemetry", K_BOOL, logd.telemetry, 0, 0, 1,
        "publish live telemetry on LCM (readable by every local user)"),

    /* Gains calibrated against the paper's Table 2 by build/bin/calibrate --fix kv=200
     * (docs/paper.md, "Calibration"). */
    KENUM("controller", "kind", ctrl.kind, ctrl_kinds, 0, SCEN_CTRL_CTRLD,
          "who closes the loop: ctrld (the reference controller) or linuxcnc"),
    KENUM("controller", "driver", ctrl.driver, drivers, 0, SCEN_DRV_SHMWIRE,
          "the controller's end of the wire: the same as [iod] driver"),
    KENUM("controller", "loop", ctrl.loop, loops, 0, SCEN_LOOP_SEMI,
          "semi: position loop on the motor encoder; full: on the linear scale"),
    KEY("controller", "kp", K_DOUBLE, ctrl.kp, 0, 1e5, 70.63, "position loop gain [1/s]"),
    KEY("controller", "kv", K_DOUBLE, ctrl.kv, 0, 1e7, 200, "velocity loop gain [V/(m/s)]"),
    KEY("controller", "ki", K_DOUBLE, ctrl.ki, 0, 1e6, 51.53,
        "velocity loop integral gain [1/s]"),
    KEY("controller", "kvff", K_DOUBLE, ctrl.kvff, 0, 2, 0.7995,
        "velocity feedforward, a fraction of the planned velocity"),
    KEY("controller", "kaff", K_DOUBLE, ctrl.kaff, 0, 1e5, 0,
        "acceleration feedforward [V/(m/s^2)]"),
    KEY("controller", "servo_frames", K_INT, ctrl.servo_frames, 1, 1000, 2,
        "frames per servo cycle: the controller runs every servo_frames frames"),
    KEY("controller", "fe_limit_m", K_DOUBLE, ctrl.fe_limit_m, 1e-9, 100, 0.005,
        "the following-error limit that kills the loop [m]"),
    KEY("controller", "u_max_v", K_POS, ctrl.u_max_v, 0, 0, 10, "the command's limit, +- [V]"),
    KEY("controller", "vel_filter_s", K_DOUBLE, ctrl.vel_filter_s, 0, 1, 0,
        "time constant of the velocity feedback's first-order filter [s] (0: none)"),

    KENUM("motion", "profile", motion.profile, profiles, 0, SCEN_PROFILE_NONE,
          "none, step, reciprocal, sine, gcode (LinuxCNC), or a path of two axes: circle, "
          "line, square"),
    KMOT("start_s", K_DOUBLE, motion.start_s, 0, 1e6, 0.1, 0,
         "bench time of the first move [s]"),
    KMOT("step_m", K_ANY, motion.step_m, 0, 0, 1e-4, ONLY(SCEN_PROFILE_STEP),
         "step: its height [m]"),
    KMOT("distance_m", K_ANY, motion.distance_m, 0, 0, 0.01, ONLY(SCEN_PROFILE_RECIPROCAL),
         "reciprocal: the stroke of a move [m]"),
    KMOT("velocity_mps", K_DOUBLE, motion.velocity_mps, 1e-9, 100, 0.0036,
         ONLY(SCEN_PROFILE_RECIPROCAL), "reciprocal: the constant velocity [m/s]"),
    KMOT("accel_time_s", K_DOUBLE, motion.accel_time_s, 1e-6, 1e6, 0.2,
         ONLY(SCEN_PROFILE_RECIPROCAL), "reciprocal: the ramp to the velocity [s]"),
    KMOT("dwell_s", K_DOUBLE, motion.dwell_s, 0, 1e6, 0.5,
         ONLY(SCEN_PROFILE_RECIPROCAL) | ONLY(SCEN_PROFILE_CIRCLE),
              "reciprocal: rest after each move; circle: rest between the CW and the CCW run "
              "[s]"),
    KMOT("cycles", K_INT, motion.cycles, 1, 1000000, 1, ONLY(SCEN_PROFILE_RECIPROCAL),
         "reciprocal: moves there and back"),
    KMOT("amplitude_m", K_POS, motion.amplitude_m, 0, 0, 0.05, ONLY(SCEN_PROFILE_SINE),
         "sine: amplitude [m]"),
    KMOT("period_s", K_DOUBLE, motion.period_s, 1e-4, 1e9, 2 * M_PI, ONLY(SCEN_PROFILE_SINE),
         "sine: period [s]"),
    {"motion", "gcode", K_STR, OFF(motion.gcode), 0, 0, NULL, 0, ONLY(SCEN_PROFILE_GCODE), 0,
     "",
     "gcode: the program LinuxCNC runs (FILE.ngc)"},
    KMOT("settle_s", K_DOUBLE, motion.settle_s, 0, 1e6, 0.5, ONLY(SCEN_PROFILE_GCODE),
         "gcode: time after a move that still counts to its following error [s]"),
    KMOT("feed_mm_min", K_DOUBLE, motion.feed_mm_min, 1, 1e5, 2000, PATHS,
         "path: feed along the path [mm/min]"),
    KMOT("accel_mps2", K_DOUBLE, motion.accel_mps2, 1e-3, 1e3, 1, PATHS,
         "path: acceleration along the path [m/s^2]"),
    KMOT("radius_mm", K_DOUBLE, motion.radius_mm, 0.1, 1e4, 50, ONLY(SCEN_PROFILE_CIRCLE),
         "circle: radius [mm]"),
    {"motion", "direction", K_ENUM, OFF(motion.direction), 0, 0, directions, 0,
     ONLY(SCEN_PROFILE_CIRCLE), SCEN_DIR_BOTH, NULL,
          "circle: cw, ccw or both (CW run, dwell, CCW run)"},
    KMOT("revolutions", K_INT, motion.revolutions, 1, 1000, 1, ONLY(SCEN_PROFILE_CIRCLE),
         "circle: full circles between the lead-in and the lead-out arc"),
    KMOT("dx_mm", K_ANY, motion.dx_mm, 0, 0, 10, ONLY(SCEN_PROFILE_LINE),
         "line: the move of the first axis [mm]"),
    KMOT("dy_mm", K_ANY, motion.dy_mm, 0, 0, 10, ONLY(SCEN_PROFILE_LINE),
         "line: the move of the second axis [mm]"),
    KMOT("side_mm", K_DOUBLE, motion.side_mm, 0.1, 1e4, 20, ONLY(SCEN_PROFILE_SQUARE),
         "square: side [mm]"),

    KEY("machine", "squareness_urad", K_DOUBLE, machine.squareness_urad, -1e5, 1e5, 0,
        "the angle between the first two axes off 90 degrees [urad]"),

    KSTR("linuxcnc", "ini", lcnc.ini, "",
         "LinuxCNC's machine configuration (default: the checkout's feed-axis for one axis, "
         "xy-table for two)"),
    KSTR("linuxcnc", "hal", lcnc.hal, "",
         "a HAL file of the scenario's, loaded after the configuration's own"),
    KEY("linuxcnc", "tail_s", K_DOUBLE, lcnc.tail_s, 0, 1e4, 0.5,
        "bench time from the program's end (or LinuxCNC's trip) to the run's end [s]"),
};
enum { NKEYS = sizeof keys / sizeof keys[0] };

/* The keys of a [fault.NAME] section, fields of struct scen_fault; `when` is the mask
 * of the fault kinds a key belongs to. The name and the kind are read first
 * (load_fault); a delay's channel defaults to the scale, as in the paper. */
#define FOFF(field) offsetof(struct scen_fault, field), sizeof(((struct scen_fault *)0)->field)
#define KIND(k) (1u << (k))
#define FEEDBACK                                                                              \
    (KIND(SCEN_FAULT_ENCODER_LOSS) | KIND(SCEN_FAULT_DELAY) | KIND(SCEN_FAULT_NOISE) |      \
     KIND(SCEN_FAULT_DROPOUT) | KIND(SCEN_FAULT_STUCK))
#define FKEY(nm, t, field, lo_, hi_, def_, when_, doc_) \
    {"fault", nm, t, FOFF(field), lo_, hi_, NULL, 0, when_, def_, NULL, doc_}
static const struct key fault_keys[] = {
    FKEY("start_s", K_DOUBLE, start_s, 0, 1e9, 0, 0, "when the fault starts [s]"),
    FKEY("end_s", K_ANY, end_s, 0, 0, -1, 0,
         "when it ends [s]; below 0: at the end of the run"),
    {"fault", "channel", K_ENUM, FOFF(channel), 0, 0, channels, 0, FEEDBACK, SCEN_CH_BOTH, NULL,
     "feedback faults: motor, scale or both encoder lines"},
    FKEY("limit_v", K_DOUBLE, limit_v, 1e-6, 1e3, 5, KIND(SCEN_FAULT_SATURATION),
         "saturation: the command's limit [V]"),
    FKEY("delay_ms", K_DOUBLE, delay_ms, 0, 1000, 0, KIND(SCEN_FAULT_DELAY),
         "delay: the feedback's extra delay [ms]"),
    FKEY("sigma_m", K_DOUBLE, sigma_m, 1e-12, 1, 1e-6, KIND(SCEN_FAULT_NOISE),
         "noise: standard deviation added to the position [m]"),
    FKEY("p", K_DOUBLE, p, 0, 1, 0.01, KIND(SCEN_FAULT_DROPOUT),
         "dropout: probability that a frame's sample is lost"),
};
enum { NFAULT_KEYS = sizeof fault_keys / sizeof fault_keys[0] };

static void set_default(void *base, const struct key *k)
{
    void *p = (char *)base + k->off;
    switch (k->type) {
    case K_ENUM:
    case K_WAIT:
    case K_INT:
        *(int *)p = (int)k->def + (k->type == K_ENUM ? k->base : 0);
        break;
    case K_U32:
        *(uint32_t *)p = (uint32_t)k->def;
        break;
    case K_I64:
        *(int64_t *)p = (int64_t)k->def;
        break;
    case K_US_AUTO:
        *(int64_t *)p = k->def < 0 ? -1 : (int64_t)(k->def * 1000);
        break;
    case K_DOUBLE:
    case K_ANY:
    case K_POS:
        *(double *)p = k->def;
        break;
    case K_BOOL:
        *(bool *)p = k->def != 0;
        break;
    case K_STR:
        snprintf(p, k->size, "%s", k->sdef);
        break;
    }
}

static void defaults(struct scenario *s)
{
    for (int i = 0; i < NKEYS; i++)
        set_default(s, &keys[i]);
}

/* The key applies to this scenario (a [motion] key to its profile). */
static bool applies(const struct scenario *s, const struct key *k)
{
    return !k->when || (k->when & ONLY(s->motion.profile));
}

/* Loads key k of section sec into base (a struct scenario, or a struct scen_fault). */
static int load_key(struct scenario *s, void *base, const char *sec, const struct key *k,
                    struct hb_err *e)
{
    struct conf *c = &s->conf;
    void *p = (char *)base + k->off;
    switch (k->type) {
    case K_ENUM: {
        int i = *(int *)p - k->base;
        TRY(conf_enum(c, sec, k->name, k->names, &i, e));
        *(int *)p = i + k->base;
        return 0;
    }
    case K_U32: {
        long v = *(uint32_t *)p;
        TRY(get_i(s, sec, k->name, &v, (long)k->lo, (long)k->hi, e));
        *(uint32_t *)p = (uint32_t)v;
        return 0;
    }
    case K_INT: {
        long v = *(int *)p;
        TRY(get_i(s, sec, k->name, &v, (long)k->lo, (long)k->hi, e));
        *(int *)p = (int)v;
        return 0;
    }
    case K_I64: {
        long v = (long)*(int64_t *)p;
        TRY(get_i(s, sec, k->name, &v, (long)k->lo, 0x7fffffffffffffffL, e));
        *(int64_t *)p = v;
        return 0;
    }
    case K_US_AUTO: {
        const struct conf_entry *en = conf_find(c, sec, k->name);
        if (!en)
            return 0; /* the default */
        if (!strcmp(en->value, "auto")) {
            *(int64_t *)p = -1;
            return 0;
        }
        char *end;
        strtod(en->value, &end);
        if (end == en->value || *end)
            return conf_err(e, -EINVAL, en, "expected auto or microseconds");
        double us = *(int64_t *)p / 1000.0;
        TRY(get_d(s, sec, k->name, &us, k->lo, k->hi, e));
        *(int64_t *)p = llround(us * 1000);
        return 0;
    }
    case K_DOUBLE:
        return get_d(s, sec, k->name, p, k->lo, k->hi, e);
    case K_ANY:
        return conf_double(c, sec, k->name, p, e);
    case K_POS:
        return get_pos(s, sec, k->name, p, e);
    case K_BOOL:
        return conf_bool(c, sec, k->name, p, e);
    case K_STR:
        return conf_str(c, sec, k->name, p, k->size, e);
    case K_WAIT: {
        const struct conf_entry *en = conf_find(c, sec, k->name);
        if (en && shm_wait_parse(en->value, p) < 0)
            return conf_err(e, -EINVAL, en, "expected spin, spin-futex or futex");
        return 0;
    }
    }
    return 0;
}

/* Loads every key of section that applies. */
static int load_section(struct scenario *s, const char *section, struct hb_err *e)
{
    for (int i = 0; i < NKEYS; i++)
        if (!strcmp(keys[i].section, section) && applies(s, &keys[i]))
            TRY(load_key(s, s, keys[i].section, &keys[i], e));
    return 0;
}

static int load_bench(struct scenario *s, struct hb_err *e)
{
    struct conf *c = &s->conf;
    struct scen_bench *b = &s->bench;
    TRY(load_section(s, "bench", e));
    if (b->plant_hz % b->frame_hz)
        return bad(s, e, "bench", conf_find(c, "bench", "plant_hz") ? "plant_hz" : "frame_hz",
                   "plant_hz %u is not a whole multiple of frame_hz %u (plantd runs "
                   "plant_hz/frame_hz substeps a frame)",
                   b->plant_hz, b->frame_hz);
    if (b->duration_s * b->frame_hz > 1e9)
        return bad(s, e, "bench", "duration_s", "too long (more than 10^9 frames)");
    /* Zero ticks would be a clock without an end (shm/clock.h: end_tick <= 0 runs until
     * stopped), so a run that never ends. */
    if (llround(b->duration_s * b->frame_hz) < 1)
        return bad(s, e, "bench", "duration_s",
                   "shorter than one frame at frame_hz %u (%g s): the run would have no tick",
                   b->frame_hz, 1.0 / b->frame_hz);
    if (!b->plant_daemon[0] || strspn(b->plant_daemon, "abcdefghijklmnopqrstuvwxyz0123456789_-") !=
                                   strlen(b->plant_daemon))
        return bad(s, e, "bench", "plant_daemon",
                   "'%s' is not a program name (letters, digits, - and _; it is looked for "
                   "beside hil)",
                   b->plant_daemon);
    return 0;
}

static int load_iod(struct scenario *s, struct hb_err *e)
{
    return load_section(s, "iod", e);
}

static int load_ctrl(struct scenario *s, struct hb_err *e)
{
    struct scen_ctrl *k = &s->ctrl;
    TRY(load_section(s, "controller", e));
    if (k->u_max_v > s->iod.adc_range_v)
        return bad(s, e, "controller", "u_max_v",
                   "beyond the ADC input range of +-%g V ([iod] adc_range_v)",
                   s->iod.adc_range_v);
    if (k->driver != s->iod.driver)
        return bad(s, e, "controller", "driver",
                   "the controller's driver (%s) must match the bench's I/O driver ([iod] "
                   "driver = %s): both ends of the same wire",
                   drivers[k->driver], drivers[s->iod.driver]);
    if (k->kind == SCEN_CTRL_LINUXCNC) {
        if (k->driver != SCEN_DRV_SHMWIRE)
            return bad(s, e, "controller", "driver",
                       "LinuxCNC's HAL component (hilbench) is wired to the bench through "
                       "shared memory: the driver must be shmwire");
        if (k->loop != SCEN_LOOP_SEMI)
            return bad(s, e, "controller", "loop",
                       "with LinuxCNC the loop is closed in its HAL file: the feed-axis "
                       "configuration closes it on the motor encoder (semi); for a "
                       "full-closed loop net hilbench.encoder.01.position to pid.pos.feedback "
                       "in your own configuration");
    }
    return 0;
}

const struct scen_lcnc_owned scen_lcnc_owned[] = {
    {"EMCMOT", "SERVO_PERIOD", "the bench's servo cycle ([controller] servo_frames)", true},
    {"JOINT_N", "FERROR", "[controller] fe_limit_m (an axis's: [axis.NAME])", false},
    {"JOINT_N", "HOME", "where the plant starts ([plant] x0_m, [axis.NAME])", false},
    {"JOINT_N", "HOME_OFFSET", "where the plant starts ([plant] x0_m, [axis.NAME])", false},
    {"JOINT_N", "INPUT_SCALE",
     "the bench's motor encoder ([plant] motor_counts_per_rev, lead_m, [axis.NAME])", false},
    {"JOINT_N", "SCALE_INPUT_SCALE",
     "the bench's linear scale at its interface ([iod] enc_res_m, [axis.NAME] enc_res_m)",
     false},
    {"DISPLAY", "DISPLAY", "hil run's front end (linuxcnc/hil-display)", false},
};
const int scen_nlcnc_owned = (int)(sizeof scen_lcnc_owned / sizeof scen_lcnc_owned[0]);

bool scenario_lcnc_owned_section(const struct scen_lcnc_owned *o, const char *section)
{
    if (strcmp(o->section, "JOINT_N"))
        return !strcmp(o->section, section);
    if (strncmp(section, "JOINT_", 6) || !section[6])
        return false;
    for (const char *c = section + 6; *c; c++)
        if (!isdigit((unsigned char)*c))
            return false;
    return true;
}

/* What may be a section or key name of LinuxCNC's INI. */
static bool ini_name(const char *s)
{
    if (!s[0])
        return false;
    for (; *s; s++)
        if (!isalnum((unsigned char)*s) && *s != '_')
            return false;
    return true;
}

/* The [linuxcnc] settings, and [linuxcnc.SECTION] KEY = value: entries of LinuxCNC's
 * INI file that the run's copy gets instead of the configuration's. The entries the
 * bench owns come from the scenario and are refused here. */
static int load_lcnc(struct scenario *s, struct hb_err *e)
{
    struct conf *c = &s->conf;
    bool lcnc = s->ctrl.kind == SCEN_CTRL_LINUXCNC;
    for (size_t i = 0; i < c->n && !lcnc; i++)
        if (!strcmp(c->v[i].section, "linuxcnc"))
            return conf_err(e, -EINVAL, &c->v[i],
                            "[linuxcnc] settings need [controller] kind = linuxcnc");
    TRY(load_section(s, "linuxcnc", e));
    const struct conf_entry *ini = conf_find(c, "linuxcnc", "ini");
    if (ini && ini->value[0])
        conf_path(c, ini, s->lcnc.ini, sizeof s->lcnc.ini);
    const struct conf_entry *hal = conf_find(c, "linuxcnc", "hal");
    if (hal && hal->value[0])
        conf_path(c, hal, s->lcnc.hal, sizeof s->lcnc.hal);
    for (size_t i = 0; i < c->n; i++) {
        struct conf_entry *en = &c->v[i];
        if (strncmp(en->section, "linuxcnc.", 9))
            continue;
        const char *sec = en->section + 9;
        en->used = true;
        if (!lcnc)
            return conf_err(e, -EINVAL, en,
                            "a [linuxcnc.*] override needs [controller] kind = linuxcnc");
        if (!ini_name(sec) || !ini_name(en->key))
            return conf_err(e, -EINVAL, en,
                            "[linuxcnc.%s] %s: a section and key of LinuxCNC's INI are letters, "
                            "digits and '_'",
                            sec, en->key);
        if (strlen(sec) >= sizeof s->lcnc.sets[0].section ||
            strlen(en->key) >= sizeof s->lcnc.sets[0].key ||
            strlen(en->value) >= sizeof s->lcnc.sets[0].value)
            return conf_err(e, -EINVAL, en, "too long for an entry of LinuxCNC's INI");
        /* What goes into the INI must stay one line of it. */
        for (const char *q = en->value; *q; q++)
            if ((unsigned char)*q < 0x20 || *q == 0x7f)
                return conf_err(e, -EINVAL, en, "a control character in the value");
        if (!strcmp(sec, "HILBENCH"))
            return conf_err(e, -EINVAL, en, "[HILBENCH] is written by hil run");
        for (int j = 0; j < scen_nlcnc_owned; j++) {
            const struct scen_lcnc_owned *o = &scen_lcnc_owned[j];
            if (scenario_lcnc_owned_section(o, sec) && !strcmp(en->key, o->key) &&
                !(o->realtime_own && s->bench.mode == SCEN_REALTIME))
                return conf_err(e, -EINVAL, en, "the bench sets it from %s%s", o->from,
                                o->realtime_own ? " (one of the scenario's own only in realtime "
                                                  "mode)"
                                                : "");
        }
        if (s->lcnc.nsets == SCEN_LCNC_MAX_SETS)
            return conf_err(e, -EINVAL, en, "more than %d overrides of LinuxCNC's INI",
                            SCEN_LCNC_MAX_SETS);
        struct scen_lcnc *l = &s->lcnc;
        /* Lengths checked above; the precision tells the compiler too. */
        snprintf(l->sets[l->nsets].section, sizeof l->sets[0].section, "%.*s",
                 (int)sizeof l->sets[0].section - 1, sec);
        snprintf(l->sets[l->nsets].key, sizeof l->sets[0].key, "%.*s",
                 (int)sizeof l->sets[0].key - 1, en->key);
        snprintf(l->sets[l->nsets].value, sizeof l->sets[0].value, "%.*s",
                 (int)sizeof l->sets[0].value - 1, en->value);
        snprintf(l->sets[l->nsets].origin, sizeof l->sets[0].origin, "%s", en->origin);
        l->nsets++;
    }
    return 0;
}

/* A path of two axes: the first two axes move, each inside its stroke. */
static int check_path(struct scenario *s, struct hb_err *e)
{
    struct scen_motion *m = &s->motion;
    if (s->naxes < 2)
        return bad(s, e, "motion", "profile",
                   "profile = %s moves two axes; the scenario has one (add [axis.x] and "
                   "[axis.y] sections, each with a key: params = FILE at least)",
                   profiles[m->profile]);
    double v = m->feed_mm_min / 60e3, lo[2], hi[2];
    const char *key = "radius_mm";
    for (int i = 0; i < 2; i++) {
        double x0 = s->axes[i].plant.x0_m;
        switch (m->profile) {
        case SCEN_PROFILE_CIRCLE:
            lo[i] = x0 - m->radius_mm * 1e-3, hi[i] = x0 + m->radius_mm * 1e-3;
            break;
        case SCEN_PROFILE_LINE: {
            double d = (i ? m->dy_mm : m->dx_mm) * 1e-3;
            lo[i] = fmin(x0, x0 + d), hi[i] = fmax(x0, x0 + d);
            key = i ? "dy_mm" : "dx_mm";
            break;
        }
        default:
            lo[i] = x0, hi[i] = x0 + m->side_mm * 1e-3;
            key = "side_mm";
            break;
        }
        const struct plant_params *pp = &s->axes[i].plant;
        if (lo[i] < 0 || hi[i] > pp->stroke_m)
            return bad(s, e, "motion", key,
                       "the path leaves axis %s's stroke: it covers %.4g .. %.4g m, the "
                       "stroke is 0 .. %.4g m (x0_m %.4g m)",
                       s->axes[i].name, lo[i], hi[i], pp->stroke_m, x0);
    }
    if (m->profile == SCEN_PROFILE_LINE && m->dx_mm == 0 && m->dy_mm == 0)
        return bad(s, e, "motion", "dx_mm", "a line of length 0 (dx_mm and dy_mm both 0)");
    /* The circle is run at the feed from its first degree: the ramp up must fit into
     * the lead-in arc, a half circle of radius R/2 (motion/path.h). */
    double lead = M_PI * m->radius_mm * 1e-3 / 2;
    if (m->profile == SCEN_PROFILE_CIRCLE && v * v / (2 * m->accel_mps2) > lead)
        return bad(s, e, "motion", "accel_mps2",
                   "%g m/s^2 does not reach the feed of %g mm/min within the lead-in arc "
                   "(%.4g mm for a radius of %g mm): it needs at least %.4g m/s^2",
                   m->accel_mps2, m->feed_mm_min, lead * 1e3, m->radius_mm,
                   v * v / (2 * lead));
    return 0;
}

static int load_motion(struct scenario *s, struct hb_err *e)
{
    struct scen_motion *m = &s->motion;
    /* The profile first: it decides which of the other keys apply. */
    for (int i = 0; i < NKEYS; i++)
        if (!strcmp(keys[i].section, "motion") && !strcmp(keys[i].name, "profile"))
            TRY(load_key(s, s, keys[i].section, &keys[i], e));
    TRY(load_section(s, "motion", e));
    /* A motion that starts at or after the run's last tick never runs: the following
     * error's window would hold no frame and every figure of the run be undefined. */
    if (m->profile != SCEN_PROFILE_NONE &&
        scenario_tick_of(s, m->start_s) >= scenario_ticks(s)) {
        const struct conf_entry *d = conf_find(&s->conf, "bench", "duration_s");
        return bad(s, e, "motion", "start_s",
                   "the motion starts at %g s, not before the run ends: [bench] duration_s = "
                   "%g (%s); start the motion earlier or make the run longer",
                   m->start_s, s->bench.duration_s, d ? d->origin : "default");
    }
    double x0 = s->plant.x0_m, stroke = s->plant.stroke_m;
    switch (m->profile) {
    case SCEN_PROFILE_NONE:
        break;
    case SCEN_PROFILE_STEP:
        if (x0 + m->step_m < 0 || x0 + m->step_m > stroke)
            return bad(s, e, "motion", "step_m",
                       "the step from x0 %.4g m leaves the stroke 0..%.4g m", x0, stroke);
        break;
    case SCEN_PROFILE_RECIPROCAL:
        if (m->distance_m == 0 || x0 + m->distance_m < 0 || x0 + m->distance_m > stroke)
            return bad(s, e, "motion", "distance_m",
                       "must be non-zero and keep x0 %.4g m + distance inside the stroke "
                       "0..%.4g m",
                       x0, stroke);
        if (fabs(m->distance_m) < m->velocity_mps * m->accel_time_s)
            return bad(s, e, "motion", "distance_m",
                       "too short to reach velocity_mps %g with accel_time_s %g (needs at "
                       "least %g m)",
                       m->velocity_mps, m->accel_time_s, m->velocity_mps * m->accel_time_s);
        break;
    case SCEN_PROFILE_SINE:
        if (x0 - m->amplitude_m < 0 || x0 + m->amplitude_m > stroke)
            return bad(s, e, "motion", "amplitude_m",
                       "x0 %.4g m +- the amplitude leaves the stroke 0..%.4g m", x0, stroke);
        break;
    case SCEN_PROFILE_CIRCLE:
    case SCEN_PROFILE_LINE:
    case SCEN_PROFILE_SQUARE:
        TRY(check_path(s, e));
        break;
    case SCEN_PROFILE_GCODE: {
        const struct conf_entry *g = conf_find(&s->conf, "motion", "gcode");
        if (!g || !g->value[0])
            return bad(s, e, "motion", "gcode", "profile = gcode needs the program: gcode = FILE.ngc");
        conf_path(&s->conf, g, m->gcode, sizeof m->gcode);
        if (s->ctrl.kind != SCEN_CTRL_LINUXCNC)
            return bad(s, e, "motion", "profile",
                       "ctrld has no G-code interpreter: profile = gcode needs [controller] "
                       "kind = linuxcnc");
        break;
    }
    }
    if (s->naxes > 1 && !scenario_profile_is_path(m->profile) &&
        m->profile != SCEN_PROFILE_NONE && m->profile != SCEN_PROFILE_GCODE)
        return bad(s, e, "motion", "profile",
                   "a scenario of %d axes moves along a path: circle, line or square (or "
                   "none, or LinuxCNC's G-code)",
                   s->naxes);
    if (s->machine.squareness_urad != 0 && s->naxes < 2)
        return bad(s, e, "machine", "squareness_urad", "squareness is between two axes; the "
                   "scenario has one");
    if (s->ctrl.kind == SCEN_CTRL_LINUXCNC && m->profile != SCEN_PROFILE_GCODE &&
        !scenario_profile_is_path(m->profile))
        return bad(s, e, "motion", "profile",
                   "LinuxCNC takes its motion from a G-code program: profile = gcode and "
                   "gcode = FILE.ngc, or a path (circle, line, square) that hil run writes "
                   "as G-code");
    return 0;
}

static int load_fault(struct scenario *s, const char *sec, struct scen_fault *f,
                      struct hb_err *e)
{
    struct conf *c = &s->conf;
    memset(f, 0, sizeof *f);
    const char *name = sec + strlen("fault.");
    /* The name is what events and summaries call the fault: it must exist and fit. */
    if (!name[0] || strlen(name) >= sizeof f->name) {
        const struct conf_entry *en = NULL;
        for (size_t i = 0; i < c->n && !en; i++)
            if (!strcmp(c->v[i].section, sec))
                en = &c->v[i];
        return hb_err_set(e, -EINVAL,
                           "%s: [%s]: a fault section is [fault.NAME] with a name of "
                           "1 to %zu characters",
                           en ? en->origin : s->path, sec, sizeof f->name - 1);
    }
    snprintf(f->name, sizeof f->name, "%s", name);
    int k = -1;
    TRY(conf_enum(c, sec, "kind", kinds, &k, e));
    if (k < 0)
        return hb_err_set(e, -EINVAL, "%s: [%s]: no kind (one of collision, saturation, "
                                       "encoder_loss, delay, noise, dropout, stuck)",
                           s->path, sec);
    f->kind = (enum scen_fault_kind)k;
    char axis[16] = "";
    TRY(conf_str(c, sec, "axis", axis, sizeof axis, e));
    if (axis[0] && (f->axis = scenario_axis(s, axis)) < 0) {
        char have[SCEN_MAX_AXES * 3 + 1] = "";
        for (int i = 0; i < s->naxes; i++)
            snprintf(have + strlen(have), sizeof have - strlen(have), "%s%s", i ? ", " : "",
                     s->axes[i].name);
        return conf_err(e, -EINVAL, conf_find(c, sec, "axis"),
                        "the scenario has no axis %s (its axes: %s)", axis, have);
    }
    for (int i = 0; i < NFAULT_KEYS; i++)
        set_default(f, &fault_keys[i]);
    if (f->kind == SCEN_FAULT_DELAY)
        f->channel = SCEN_CH_SCALE; /* the paper delays the separate detector's signal */
    for (int i = 0; i < NFAULT_KEYS; i++)
        if (!fault_keys[i].when || (fault_keys[i].when & KIND(f->kind)))
            TRY(load_key(s, f, sec, &fault_keys[i], e));
    if (conf_find(c, sec, "end_s") && !(f->end_s > f->start_s))
        return bad(s, e, sec, "end_s", "must be after start_s (%g)", f->start_s);
    if (f->kind >= SCEN_FAULT_ENCODER_LOSS && f->channel == 0)
        return bad(s, e, sec, "channel", "expected motor, scale or both");
    if (f->kind == SCEN_FAULT_DELAY) {
        double frames = f->delay_ms * 1e-3 * s->bench.frame_hz;
        if (fabs(frames - round(frames)) > 1e-6) {
            double step = 1e3 / s->bench.frame_hz;
            return bad(s, e, sec, "delay_ms",
                       "not a whole number of frames at frame_hz %u (%g ms each): use %g or "
                       "%g, or a frame_hz that divides it",
                       s->bench.frame_hz, step, floor(frames) * step, ceil(frames) * step);
        }
        if (round(frames) > SCEN_DELAY_MAX_FRAMES)
            return bad(s, e, sec, "delay_ms",
                       "longer than faultd's delay line: %d frames, %g ms at frame_hz %u",
                       SCEN_DELAY_MAX_FRAMES, SCEN_DELAY_MAX_FRAMES * 1e3 / s->bench.frame_hz,
                       s->bench.frame_hz);
    }
    return 0;
}

int scenario_plant_params(struct conf *c, struct conf *extra, struct plant_params *p,
                          struct hb_err *e)
{
    char path[512] = "params/paper.ini";
    const struct conf_entry *en = c ? conf_find(c, "plant", "params") : NULL;
    if (en)
        conf_path(c, en, path, sizeof path);
    int rc = plant_params_load(p, path, e);
    if (rc < 0) {
        if (en)
            hb_err_prefix(e, rc, "%s: [plant] params", en->origin);
        return rc;
    }
    if (c && (rc = plant_params_apply(p, c, "plant", e)) < 0)
        return rc;
    if (extra && extra->n && (rc = plant_params_apply(p, extra, "plant", e)) < 0)
        return rc;
    return 0;
}

/* What plantd will check when it starts (plant_init at 1/plant_hz: the integrator's
 * step for this mass and friction), and that every parameter is plausible, so a bad
 * plant fails here, before anything starts, and not in plantd after ten restarts. */
static int check_plant(const struct scenario *s, const struct plant_params *p,
                       struct hb_err *e)
{
    int rc = plant_params_plausible(p, e);
    if (rc < 0)
        return rc;
    struct plant *pl = malloc(sizeof *pl);
    if (!pl)
        return hb_err_set(e, -ENOMEM, "out of memory");
    rc = plant_init(pl, p, 1.0 / s->bench.plant_hz, e);
    free(pl);
    return rc;
}

/* The keys of an [axis.NAME] section besides the plant's own. */
static const char *const axis_ctrl_keys[] = {"kp",   "kv",         "ki",           "kvff",
                                             "kaff", "fe_limit_m", "vel_filter_s", NULL};

static bool is_plant_key(const char *k)
{
    for (int i = 0; i < PLANT_KEY_COUNT; i++)
        if (!strcmp(plant_key_name((enum plant_key)i), k))
            return true;
    return false;
}

/* The [controller] key that an axis section's gain overrides. */
static const struct key *ctrl_key(const char *name)
{
    for (int i = 0; i < NKEYS; i++)
        if (!strcmp(keys[i].section, "controller") && !strcmp(keys[i].name, name))
            return &keys[i];
    return NULL;
}

static int load_axis(struct scenario *s, const char *sec, struct scen_axis *a,
                     struct hb_err *e)
{
    struct conf *c = &s->conf;
    snprintf(a->name, sizeof a->name, "%s", sec + strlen("axis."));
    /* Only known keys: a typo must not become a plant parameter's "unknown" error. */
    for (size_t i = 0; i < c->n; i++) {
        const struct conf_entry *en = &c->v[i];
        if (strcmp(en->section, sec))
            continue;
        bool known = is_plant_key(en->key) || !strcmp(en->key, "params") ||
                     !strcmp(en->key, "enc_res_m") || !strcmp(en->key, "scale_error_ppm");
        for (int j = 0; axis_ctrl_keys[j]; j++)
            known |= !strcmp(en->key, axis_ctrl_keys[j]);
        if (!known)
            return conf_err(e, -EINVAL, en,
                            "not a key of an axis: params, a plant parameter (params/paper.ini "
                            "lists them), kp, kv, ki, kvff, kaff, fe_limit_m, vel_filter_s, "
                            "enc_res_m or scale_error_ppm");
    }
    snprintf(a->params_path, sizeof a->params_path, "%s", s->params_path);
    const struct conf_entry *pe = conf_find(c, sec, "params");
    if (pe)
        conf_path(c, pe, a->params_path, sizeof a->params_path);
    int rc = plant_params_load(&a->plant, a->params_path, e);
    if (rc < 0) {
        if (pe)
            hb_err_prefix(e, rc, "%s: [%s] params", pe->origin, sec);
        return rc;
    }
    /* [plant]'s overrides hold for every axis; scenario_plant_params consumed them. */
    struct conf pl;
    conf_init(&pl);
    for (size_t i = 0; i < c->n && rc == 0; i++)
        if (!strcmp(c->v[i].section, "plant") && strcmp(c->v[i].key, "params"))
            rc = conf_put(&pl, "plant", c->v[i].key, c->v[i].value, c->v[i].origin);
    if (rc == 0)
        rc = plant_params_apply(&a->plant, &pl, "plant", e);
    conf_free(&pl);
    if (rc == -ENOMEM)
        return hb_err_set(e, rc, "out of memory");
    if (rc < 0)
        return rc;
    a->ctrl = s->ctrl;
    for (int j = 0; axis_ctrl_keys[j]; j++) {
        const struct key *k = ctrl_key(axis_ctrl_keys[j]);
        struct key ak = *k;
        ak.section = sec;
        ak.off = k->off - offsetof(struct scenario, ctrl);
        TRY(load_key(s, &a->ctrl, sec, &ak, e));
    }
    a->enc_res_m = s->iod.enc_res_m;
    TRY(get_d(s, sec, "enc_res_m", &a->enc_res_m, 1e-10, 1e-3, e));
    TRY(get_d(s, sec, "scale_error_ppm", &a->scale_error_ppm, -1e5, 1e5, e));
    TRY(plant_params_apply(&a->plant, c, sec, e));
    if ((rc = check_plant(s, &a->plant, e)) < 0)
        return hb_err_prefix(e, rc, "[%s]", sec);
    return 0;
}

/* [axis.NAME] sections, numbered in SCEN_AXIS_NAMES' order; none: the one axis of
 * [plant], [controller] and [iod]. */
static int load_axes(struct scenario *s, struct hb_err *e)
{
    struct conf *c = &s->conf;
    char names[SCEN_MAX_AXES + 1][64];
    size_t n = conf_sections(c, "axis.", names, SCEN_MAX_AXES + 1);
    if (n == 0) {
        s->naxes = 1;
        struct scen_axis *a = &s->axes[0];
        snprintf(a->name, sizeof a->name, "x");
        a->plant = s->plant;
        snprintf(a->params_path, sizeof a->params_path, "%s", s->params_path);
        a->ctrl = s->ctrl;
        a->enc_res_m = s->iod.enc_res_m;
        a->scale_error_ppm = 0;
        return 0;
    }
    if (n > SCEN_MAX_AXES)
        return hb_err_set(e, -EINVAL, "%s: more than %d [axis.*] sections", s->path,
                           SCEN_MAX_AXES);
    int order[SCEN_MAX_AXES];
    for (size_t i = 0; i < n; i++) {
        const char *nm = names[i] + strlen("axis.");
        const char *at = strlen(nm) == 1 ? strchr(SCEN_AXIS_NAMES, nm[0]) : NULL;
        if (!at || !nm[0]) {
            const struct conf_entry *en = NULL;
            for (size_t j = 0; j < c->n && !en; j++)
                if (!strcmp(c->v[j].section, names[i]))
                    en = &c->v[j];
            return hb_err_set(e, -EINVAL, "%s: [%s]: an axis is called x, y or z",
                               en ? en->origin : s->path, names[i]);
        }
        order[i] = (int)(at - SCEN_AXIS_NAMES);
    }
    s->naxes = 0;
    s->axis_sections = true;
    for (int want = 0; want < (int)strlen(SCEN_AXIS_NAMES); want++)
        for (size_t i = 0; i < n; i++)
            if (order[i] == want)
                TRY(load_axis(s, names[i], &s->axes[s->naxes++], e));
    /* The one-axis code reads plant, ctrl and iod: they are the first axis. */
    s->plant = s->axes[0].plant;
    s->ctrl = s->axes[0].ctrl;
    s->iod.enc_res_m = s->axes[0].enc_res_m;
    if (s->naxes > 1 && s->iod.driver != SCEN_DRV_SHMWIRE)
        return hb_err_set(e, -EINVAL, "%s: %zu axes ([%s] ...): not with [iod] driver = %s: "
                           "the SocketCAN and LCM drivers carry one axis; use shmwire",
                           s->path, n, names[0], drivers[s->iod.driver]);
    return 0;
}

int scenario_axis(const struct scenario *s, const char *name)
{
    for (int i = 0; i < s->naxes; i++)
        if (!strcmp(s->axes[i].name, name))
            return i;
    return -1;
}

bool scenario_profile_is_path(enum scen_profile p)
{
    return p == SCEN_PROFILE_CIRCLE || p == SCEN_PROFILE_LINE || p == SCEN_PROFILE_SQUARE;
}

void scenario_axis_params_file(const struct scenario *s, int i, const char *params_file,
                               char *out, size_t len)
{
    size_t n = strlen(params_file);
    if (i == 0 || n < 4 || strcmp(params_file + n - 4, ".ini"))
        snprintf(out, len, "%s", params_file);
    else
        snprintf(out, len, "%.*s.%s.ini", (int)(n - 4), params_file, s->axes[i].name);
}

int scenario_load(struct scenario *s, const char *path, char *const *sets, int nsets,
                  struct hb_err *e)
{
    memset(s, 0, sizeof *s);
    snprintf(s->path, sizeof s->path, "%s", path);
    defaults(s);
    int rc = conf_load(&s->conf, path, e);
    if (rc < 0)
        return rc;
    for (int i = 0; i < nsets; i++)
        if ((rc = conf_set(&s->conf, sets[i], e)) < 0)
            goto fail;
    snprintf(s->params_path, sizeof s->params_path, "params/paper.ini");
    const struct conf_entry *pe = conf_find(&s->conf, "plant", "params");
    if (pe)
        conf_path(&s->conf, pe, s->params_path, sizeof s->params_path);
    if ((rc = load_bench(s, e)) < 0 ||
        (rc = scenario_plant_params(&s->conf, NULL, &s->plant, e)) < 0 ||
        (rc = check_plant(s, &s->plant, e)) < 0 || (rc = load_iod(s, e)) < 0 ||
        (rc = load_ctrl(s, e)) < 0 || (rc = load_axes(s, e)) < 0 ||
        (rc = load_section(s, "machine", e)) < 0 || (rc = load_motion(s, e)) < 0 ||
        (rc = load_lcnc(s, e)) < 0 || (rc = load_section(s, "logd", e)) < 0)
        goto fail;
    char names[SCEN_MAX_FAULTS + 1][64];
    size_t nf = conf_sections(&s->conf, "fault.", names, SCEN_MAX_FAULTS + 1);
    if (nf > SCEN_MAX_FAULTS) {
        rc = hb_err_set(e, -EINVAL, "%s: more than %d [fault.*] sections", path,
                         SCEN_MAX_FAULTS);
        goto fail;
    }
    for (size_t i = 0; i < nf; i++)
        if ((rc = load_fault(s, names[i], &s->faults[s->nfaults++], e)) < 0)
            goto fail;
    /* Whatever no section consumed: a typo, or a key of another section. */
    if ((rc = conf_unused(&s->conf, e)) < 0)
        goto fail;
    return 0;
fail:
    conf_free(&s->conf);
    return rc;
}

int64_t scenario_ticks(const struct scenario *s)
{
    return (int64_t)llround(s->bench.duration_s * s->bench.frame_hz);
}

int64_t scenario_spin_ns(const struct scenario *s, bool lockstep)
{
    if (s->bench.spin_ns >= 0)
        return s->bench.spin_ns;
    /* LinuxCNC's servo thread keeps its own period even in lockstep: the bench waits
     * most of each cycle for it, and polling through that would take the CPU from it. */
    if (s->ctrl.kind == SCEN_CTRL_LINUXCNC)
        return SCEN_SPIN_REALTIME_NS;
    return lockstep ? SCEN_SPIN_LOCKSTEP_NS : SCEN_SPIN_REALTIME_NS;
}

uint32_t scenario_horizon(const struct scenario *s, const char **why)
{
    const char *w;
    uint32_t h = 1;
    if (!s->bench.lookahead)
        w = "per frame ([bench] lookahead = off)";
    else if (s->iod.driver == SCEN_DRV_SOCKETCAN)
        w = "per frame (the SocketCAN drive answers one SYNC a frame)";
    else if (s->iod.driver == SCEN_DRV_LCM)
        w = "per frame (the LCM driver exchanges one message a frame)";
    else if (s->ctrl.servo_frames <= 1)
        w = "per frame (the servo cycle is one frame)";
    else {
        h = (uint32_t)s->ctrl.servo_frames;
        w = "a servo cycle at a time";
    }
    if (why)
        *why = w;
    return h;
}

double scenario_servo_s(const struct scenario *s)
{
    return s->ctrl.servo_frames / (double)s->bench.frame_hz;
}

int64_t scenario_tick_of(const struct scenario *s, double t_s)
{
    if (t_s < 0)
        return INT64_MAX;
    return (int64_t)llround(t_s * s->bench.frame_hz);
}

/* "; <origin>" of a key, or "; default". */
static const char *from(const struct scenario *s, const char *sec, const char *key)
{
    for (size_t i = 0; i < s->conf.n; i++)
        if (!strcmp(s->conf.v[i].section, sec) && !strcmp(s->conf.v[i].key, key))
            return s->conf.v[i].origin;
    return "default";
}

#define W_D(sec, key, val) fprintf(f, "%s = %.17g ; %s\n", key, (double)(val), from(s, sec, key))
/* Integers as integers: a seed of 123456789012345678 through %.17g would come back
 * as 1.2345678901234568e+17, which the daemons' conf_int refuses. */
#define W_I(sec, key, val)                                                                     \
    fprintf(f, "%s = %lld ; %s\n", key, (long long)(val), from(s, sec, key))
#define W_S(sec, key, val) fprintf(f, "%s = %s ; %s\n", key, val, from(s, sec, key))

static void write_key(const struct scenario *s, const void *base, const char *sec,
                      const struct key *k, FILE *f)
{
    const void *p = (const char *)base + k->off;
    const char *key = k->name;
    switch (k->type) {
    case K_ENUM:
        W_S(sec, key, k->names[*(const int *)p - k->base]);
        break;
    case K_U32:
        W_I(sec, key, *(const uint32_t *)p);
        break;
    case K_INT:
        W_I(sec, key, *(const int *)p);
        break;
    case K_I64:
        W_I(sec, key, *(const int64_t *)p);
        break;
    case K_US_AUTO:
        if (*(const int64_t *)p < 0)
            W_S(sec, key, "auto");
        else
            W_D(sec, key, *(const int64_t *)p / 1000.0);
        break;
    case K_DOUBLE:
    case K_ANY:
    case K_POS:
        W_D(sec, key, *(const double *)p);
        break;
    case K_BOOL:
        W_S(sec, key, *(const bool *)p ? "on" : "off");
        break;
    case K_STR:
        W_S(sec, key, (const char *)p);
        break;
    case K_WAIT:
        W_S(sec, key, shm_wait_name(*(const enum shm_wait_kind *)p));
        break;
    }
}

static void write_section(const struct scenario *s, const char *section, FILE *f)
{
    fprintf(f, "\n[%s]\n", section);
    for (int i = 0; i < NKEYS; i++)
        if (!strcmp(keys[i].section, section) && applies(s, &keys[i]))
            write_key(s, s, section, &keys[i], f);
}

int scenario_write(const struct scenario *s, FILE *f, const char *params_file)
{
    char names[SCEN_MAX_AXES][600];
    const char *pf[SCEN_MAX_AXES];
    for (int i = 0; i < SCEN_MAX_AXES; i++) {
        scenario_axis_params_file(s, i, params_file, names[i], sizeof names[i]);
        pf[i] = names[i];
    }
    return scenario_write_axes(s, f, pf);
}

int scenario_write_axes(const struct scenario *s, FILE *f, const char *const *params_files)
{
    const char *params_file = params_files[0];
    fprintf(f, "; resolved from %s: every value, with where it came from\n", s->path);
    write_section(s, "bench", f);
    fprintf(f, "\n[plant]\n");
    fprintf(f, "params = %s ; resolved from %s and the [plant] overrides\n", params_file,
            s->params_path);
    write_section(s, "iod", f);
    write_section(s, "controller", f);
    write_section(s, "motion", f);
    write_section(s, "logd", f);
    if (s->axis_sections) {
        for (int i = 0; i < s->naxes; i++) {
            const struct scen_axis *a = &s->axes[i];
            char sec[16];
            snprintf(sec, sizeof sec, "axis.%s", a->name);
            fprintf(f, "\n[%s]\n", sec);
            /* The first axis's plant is [plant]'s file, resolved with its overrides. */
            if (i > 0)
                fprintf(f, "params = %s ; resolved from %s and the overrides\n",
                        params_files[i], a->params_path);
            for (int j = 0; axis_ctrl_keys[j]; j++) {
                const struct key *k = ctrl_key(axis_ctrl_keys[j]);
                struct key ak = *k;
                ak.off = k->off - offsetof(struct scenario, ctrl);
                write_key(s, &a->ctrl, sec, &ak, f);
            }
            W_D(sec, "enc_res_m", a->enc_res_m);
            W_D(sec, "scale_error_ppm", a->scale_error_ppm);
        }
        write_section(s, "machine", f);
    }
    if (s->ctrl.kind == SCEN_CTRL_LINUXCNC) {
        write_section(s, "linuxcnc", f);
        for (int i = 0; i < s->lcnc.nsets; i++) {
            bool first = true;
            for (int j = 0; j < i; j++)
                first &= strcmp(s->lcnc.sets[j].section, s->lcnc.sets[i].section) != 0;
            if (!first)
                continue;
            fprintf(f, "\n[linuxcnc.%s]\n", s->lcnc.sets[i].section);
            for (int j = i; j < s->lcnc.nsets; j++)
                if (!strcmp(s->lcnc.sets[j].section, s->lcnc.sets[i].section))
                    fprintf(f, "%s = %s ; %s\n", s->lcnc.sets[j].key, s->lcnc.sets[j].value,
                            s->lcnc.sets[j].origin);
        }
    }
    for (int i = 0; i < s->nfaults; i++) {
        const struct scen_fault *ft = &s->faults[i];
        char sec[64];
        snprintf(sec, sizeof sec, "fault.%s", ft->name);
        fprintf(f, "\n[%s]\n", sec);
        W_S(sec, "kind", kinds[ft->kind]);
        if (s->axis_sections)
            W_S(sec, "axis", s->axes[ft->axis].name);
        for (int j = 0; j < NFAULT_KEYS; j++) {
            const struct key *k = &fault_keys[j];
            bool open_end = !strcmp(k->name, "end_s") && ft->end_s < 0;
            if ((!k->when || (k->when & KIND(ft->kind))) && !open_end)
                write_key(s, ft, sec, k, f);
        }
    }
    return ferror(f) ? -EIO : 0;
}

void scenario_free(struct scenario *s)
{
    conf_free(&s->conf);
}

/* ---- the key reference (hil run --keys, docs/keys.md) ------------------------------ */

static void key_type_text(const struct key *k, char *out, size_t len)
{
    switch (k->type) {
    case K_ENUM: {
        size_t o = 0;
        for (int i = 0; k->names[i] && o < len; i++)
            if (k->names[i][0])
                o += (size_t)snprintf(out + o, len - o, "%s%s", o ? " \\| " : "", k->names[i]);
        return;
    }
    case K_U32:
    case K_INT:
    case K_I64:
        snprintf(out, len, "integer %.15g .. %.15g", k->lo, k->hi);
        return;
    case K_DOUBLE:
        snprintf(out, len, "number %g .. %g", k->lo, k->hi);
        return;
    case K_ANY:
        snprintf(out, len, "number");
        return;
    case K_POS:
        snprintf(out, len, "number > 0");
        return;
    case K_BOOL:
        snprintf(out, len, "on \\| off");
        return;
    case K_STR:
        snprintf(out, len, "text");
        return;
    case K_WAIT:
        snprintf(out, len, "spin \\| spin-futex \\| futex");
        return;
    case K_US_AUTO:
        snprintf(out, len, "us %g .. %g, or auto", k->lo, k->hi);
        return;
    }
}

static void key_default_text(const struct key *k, char *out, size_t len)
{
    switch (k->type) {
    case K_ENUM:
        snprintf(out, len, "%s",
                 k->names[(int)k->def][0] ? k->names[(int)k->def] : "(the kind's)");
        return;
    case K_BOOL:
        snprintf(out, len, "%s", k->def != 0 ? "on" : "off");
        return;
    case K_STR:
        snprintf(out, len, "%s", k->sdef && k->sdef[0] ? k->sdef : "(none)");
        return;
    case K_WAIT:
        snprintf(out, len, "%s", shm_wait_name((enum shm_wait_kind)(int)k->def));
        return;
    case K_US_AUTO:
        if (k->def < 0) {
            snprintf(out, len, "auto");
            return;
        }
        break;
    default:
        break;
    }
    snprintf(out, len, "%.15g", k->def);
}

static void key_rows(FILE *f, const struct key *k, int n, const char *section)
{
    fprintf(f, "| key | takes | default | meaning |\n|---|---|---|---|\n");
    for (int i = 0; i < n; i++) {
        if (section && strcmp(k[i].section, section))
            continue;
        char type[160], def[160];
        key_type_text(&k[i], type, sizeof type);
        key_default_text(&k[i], def, sizeof def);
        fprintf(f, "| `%s` | %s | %s | %s |\n", k[i].name, type, def, k[i].doc);
    }
}

void scenario_keys_write(FILE *f)
{
    fprintf(f,
            "# Scenario keys\n\n"
            "Every key a scenario file takes, from the table `hil run` checks them with\n"
            "(scenario/scenario.c): `hil run --keys` prints this page, and `make test` fails\n"
            "when docs/keys.md differs from it. A key outside these, or one the scenario\n"
            "does not use (a motion key of another profile), is refused with its file and\n"
            "line; `hil run --set SECTION.KEY=VALUE` sets any of them.\n");
    static const char *const sections[] = {"bench",  "iod",     "logd",     "controller",
                                           "motion", "machine", "linuxcnc", NULL};
    for (int s = 0; sections[s]; s++) {
        fprintf(f, "\n## [%s]\n\n", sections[s]);
        if (!strcmp(sections[s], "machine"))
            fprintf(f, "With two axes or more: the geometry no sensor sees.\n\n");
        if (!strcmp(sections[s], "linuxcnc"))
            fprintf(f, "With `[controller] kind = linuxcnc` (docs/linuxcnc.md).\n\n");
        key_rows(f, keys, NKEYS, sections[s]);
    }
    fprintf(f, "\n## [plant]\n\n"
               "`params = FILE` (default: params/paper.ini), then any plant parameter, which\n"
               "overrides the file's: params/paper.ini lists each with its unit and meaning,\n"
               "docs/model.md gives its role in the model.\n");
    fprintf(f, "\n## [axis.NAME]\n\n"
               "An axis of several (NAME x, y or z); none: the one axis of `[plant]`,\n"
               "`[controller]` and `[iod]`. `params = FILE`, any plant parameter (after\n"
               "`[plant]`'s), `enc_res_m` (default `[iod]`'s), `scale_error_ppm` (the scale's\n"
               "error, -1e5 .. 1e5, default 0) and the controller's");
    for (int j = 0; axis_ctrl_keys[j]; j++)
        fprintf(f, "%s `%s`", j ? "," : "", axis_ctrl_keys[j]);
    fprintf(f, " (default `[controller]`'s).\n");
    fprintf(f, "\n## [fault.NAME]\n\n"
               "`kind` (");
    for (int i = 0; kinds[i]; i++)
        fprintf(f, "%s%s", i ? " \\| " : "", kinds[i]);
    fprintf(f, "), `axis` (default the first) and:\n\n");
    key_rows(f, fault_keys, NFAULT_KEYS, NULL);
    fprintf(f, "\n## [linuxcnc.SECTION]\n\n"
               "`KEY = value`: an entry of LinuxCNC's INI in the run's copy. The bench owns\n"
               "these, and refuses them here (`JOINT_N`: every joint):\n\n");
    for (int i = 0; i < scen_nlcnc_owned; i++)
        fprintf(f, "- `[%s] %s`: %s%s\n", scen_lcnc_owned[i].section, scen_lcnc_owned[i].key,
                scen_lcnc_owned[i].from,
                scen_lcnc_owned[i].realtime_own ? " (the scenario's own in realtime mode)"
                                                : "");
}
