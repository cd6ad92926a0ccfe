#include "scenario/scenario.h"

#include <errno.h>
#include <stdarg.h>
#include <math.h>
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
static const char *const profiles[] = {"none", "step", "reciprocal", "sine", NULL};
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
static int bad(struct scenario *s, struct hil_err *e, const char *sec, const char *key,
               const char *fmt, ...) __attribute__((format(printf, 5, 6)));
static int bad(struct scenario *s, struct hil_err *e, const char *sec, const char *key,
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
    return hil_err_set(e, -EINVAL, "%s: [%s] %s (default): %s", s->path, sec, key, why);
}

/* Typed getters with a range: the value keeps its default when the key is absent.
 * Every number that divides, sizes or counts something in a daemon has one (issue 11:
 * enc_res_m = 1e-300 made encoder counts overflow int64), wide enough for any axis. */
static int get_d(struct scenario *s, const char *sec, const char *key, double *v, double lo,
                 double hi, struct hil_err *e)
{
    TRY(conf_double(&s->conf, sec, key, v, e));
    if (*v < lo || *v > hi)
        return bad(s, e, sec, key, "must be between %g and %g", lo, hi);
    return 0;
}

static int get_pos(struct scenario *s, const char *sec, const char *key, double *v,
                   struct hil_err *e)
{
    TRY(conf_double(&s->conf, sec, key, v, e));
    if (!(*v > 0))
        return bad(s, e, sec, key, "must be positive");
    return 0;
}

static int get_i(struct scenario *s, const char *sec, const char *key, long *v, long lo,
                 long hi, struct hil_err *e)
{
    TRY(conf_int(&s->conf, sec, key, v, e));
    if (*v < lo || *v > hi)
        return bad(s, e, sec, key, "must be an integer between %ld and %ld", lo, hi);
    return 0;
}

static void defaults(struct scenario *s)
{
    s->bench = (struct scen_bench){SCEN_LOCKSTEP, 10000, 80000, 5.0, 1, SHM_WAIT_SPIN_FUTEX,
                                   5000, 50, true, true, "plantd"};
    s->iod = (struct scen_iod){.driver = SCEN_DRV_SHMWIRE,
                               .adc_range_v = 10,
                               .adc_bits = 16,
                               .adc_noise_v = 0,
                               .enc_res_m = 1e-6,
                               .edge_rate_hz = 80000,
                               .can_if = "can0",
                               .can_node = 1,
                               .lcm_url = "udpm://239.255.76.67:7667?ttl=0",
                               .hold_frames = 10};
    /* Calibrated against the paper's Table 2 by build/bin/calibrate --fix kv=200
     * (docs/paper.md, "Calibration"). */
    s->ctrl = (struct scen_ctrl){.driver = SCEN_DRV_SHMWIRE,
                                 .loop = SCEN_LOOP_SEMI,
                                 .kp = 70.63,
                                 .kv = 200,
                                 .ki = 51.53,
                                 .kvff = 0.7995,
                                 .kaff = 0,
                                 .servo_frames = 2,
                                 .fe_limit_m = 0.005,
                                 .u_max_v = 10,
                                 .vel_filter_s = 0};
    s->motion = (struct scen_motion){.profile = SCEN_PROFILE_NONE,
                                     .start_s = 0.1,
                                     .step_m = 1e-4,
                                     .distance_m = 0.01,
                                     .velocity_mps = 0.0036,
                                     .accel_time_s = 0.2,
                                     .dwell_s = 0.5,
                                     .cycles = 1,
                                     .amplitude_m = 0.05,
                                     .period_s = 2 * M_PI};
}

static int load_bench(struct scenario *s, struct hil_err *e)
{
    struct conf *c = &s->conf;
    struct scen_bench *b = &s->bench;
    int i = b->mode - 1;
    TRY(conf_enum(c, "bench", "mode", modes, &i, e));
    b->mode = (enum scen_mode)(i + 1);
    long v = b->frame_hz;
    TRY(get_i(s, "bench", "frame_hz", &v, 100, 1000000, e));
    b->frame_hz = (uint32_t)v;
    v = b->plant_hz;
    TRY(get_i(s, "bench", "plant_hz", &v, 100, 10000000, e));
    b->plant_hz = (uint32_t)v;
    if (b->plant_hz % b->frame_hz)
        return bad(s, e, "bench", conf_find(c, "bench", "plant_hz") ? "plant_hz" : "frame_hz",
                   "plant_hz %u is not a whole multiple of frame_hz %u (plantd runs "
                   "plant_hz/frame_hz substeps a frame)",
                   b->plant_hz, b->frame_hz);
    TRY(get_pos(s, "bench", "duration_s", &b->duration_s, e));
    if (b->duration_s * b->frame_hz > 1e9)
        return bad(s, e, "bench", "duration_s", "too long (more than 10^9 frames)");
    /* Zero ticks would be a clock without an end (shm/clock.h: end_tick <= 0 runs until
     * stopped), so a run that never ends. */
    if (llround(b->duration_s * b->frame_hz) < 1)
        return bad(s, e, "bench", "duration_s",
                   "shorter than one frame at frame_hz %u (%g s): the run would have no tick",
                   b->frame_hz, 1.0 / b->frame_hz);
    long seed = (long)b->seed;
    TRY(get_i(s, "bench", "seed", &seed, 0, 0x7fffffffffffffffL, e));
    b->seed = (uint64_t)seed;
    const struct conf_entry *en = conf_find(c, "bench", "wait");
    if (en && shm_wait_parse(en->value, &b->wait) < 0)
        return conf_err(e, -EINVAL, en, "expected spin, spin-futex or futex");
    double spin_us = b->spin_ns / 1000.0;
    TRY(get_d(s, "bench", "spin_us", &spin_us, 0, 1e6, e));
    b->spin_ns = (int64_t)(spin_us * 1000);
    v = b->rt_prio;
    TRY(get_i(s, "bench", "rt_prio", &v, 0, 99, e));
    b->rt_prio = (int)v;
    TRY(conf_bool(c, "bench", "rt_pin", &b->rt_pin, e));
    TRY(conf_bool(c, "bench", "lookahead", &b->lookahead, e));
    TRY(conf_str(c, "bench", "plant_daemon", b->plant_daemon, sizeof b->plant_daemon, e));
    if (!b->plant_daemon[0] || strspn(b->plant_daemon, "abcdefghijklmnopqrstuvwxyz0123456789_-") !=
                                   strlen(b->plant_daemon))
        return bad(s, e, "bench", "plant_daemon",
                   "'%s' is not a program name (letters, digits, - and _; it is looked for "
                   "beside hil)",
                   b->plant_daemon);
    return 0;
}

static int load_iod(struct scenario *s, struct hil_err *e)
{
    struct conf *c = &s->conf;
    struct scen_iod *o = &s->iod;
    int i = o->driver;
    TRY(conf_enum(c, "iod", "driver", drivers, &i, e));
    o->driver = (enum scen_driver)i;
    TRY(get_d(s, "iod", "adc_range_v", &o->adc_range_v, 1e-3, 1e3, e));
    long v = o->adc_bits;
    TRY(get_i(s, "iod", "adc_bits", &v, 8, 24, e));
    o->adc_bits = (int)v;
    TRY(get_d(s, "iod", "adc_noise_v", &o->adc_noise_v, 0, 10, e));
    TRY(get_d(s, "iod", "enc_res_m", &o->enc_res_m, 1e-10, 1e-3, e));
    TRY(get_d(s, "iod", "edge_rate_hz", &o->edge_rate_hz, 0, 1e9, e));
    TRY(conf_str(c, "iod", "can_if", o->can_if, sizeof o->can_if, e));
    v = o->can_node;
    TRY(get_i(s, "iod", "can_node", &v, 1, 127, e));
    o->can_node = (int)v;
    TRY(conf_str(c, "iod", "lcm_url", o->lcm_url, sizeof o->lcm_url, e));
    v = o->hold_frames;
    TRY(get_i(s, "iod", "hold_frames", &v, 0, 1000000, e));
    o->hold_frames = (int)v;
    return 0;
}

static int load_ctrl(struct scenario *s, struct hil_err *e)
{
    struct conf *c = &s->conf;
    struct scen_ctrl *k = &s->ctrl;
    int i = k->driver;
    TRY(conf_enum(c, "controller", "driver", drivers, &i, e));
    k->driver = (enum scen_driver)i;
    i = k->loop;
    TRY(conf_enum(c, "controller", "loop", loops, &i, e));
    k->loop = (enum scen_loop)i;
    TRY(get_d(s, "controller", "kp", &k->kp, 0, 1e5, e));
    TRY(get_d(s, "controller", "kv", &k->kv, 0, 1e7, e));
    TRY(get_d(s, "controller", "ki", &k->ki, 0, 1e6, e));
    TRY(get_d(s, "controller", "kvff", &k->kvff, 0, 2, e));
    TRY(get_d(s, "controller", "kaff", &k->kaff, 0, 1e5, e));
    long v = k->servo_frames;
    TRY(get_i(s, "controller", "servo_frames", &v, 1, 1000, e));
    k->servo_frames = (int)v;
    TRY(get_d(s, "controller", "fe_limit_m", &k->fe_limit_m, 1e-9, 100, e));
    TRY(get_pos(s, "controller", "u_max_v", &k->u_max_v, e));
    TRY(get_d(s, "controller", "vel_filter_s", &k->vel_filter_s, 0, 1, e));
    if (k->u_max_v > s->iod.adc_range_v)
        return bad(s, e, "controller", "u_max_v",
                   "beyond the ADC input range of +-%g V ([iod] adc_range_v)",
                   s->iod.adc_range_v);
    if (k->driver != s->iod.driver)
        return bad(s, e, "controller", "driver",
                   "the controller's driver (%s) must match the bench's I/O driver ([iod] "
                   "driver = %s): both ends of the same wire",
                   drivers[k->driver], drivers[s->iod.driver]);
    return 0;
}

static int load_motion(struct scenario *s, struct hil_err *e)
{
    struct conf *c = &s->conf;
    struct scen_motion *m = &s->motion;
    int i = m->profile;
    TRY(conf_enum(c, "motion", "profile", profiles, &i, e));
    m->profile = (enum scen_profile)i;
    TRY(get_d(s, "motion", "start_s", &m->start_s, 0, 1e6, e));
    double x0 = s->plant.x0_m, stroke = s->plant.stroke_m;
    switch (m->profile) {
    case SCEN_PROFILE_NONE:
        break;
    case SCEN_PROFILE_STEP:
        TRY(conf_double(c, "motion", "step_m", &m->step_m, e));
        if (x0 + m->step_m < 0 || x0 + m->step_m > stroke)
            return bad(s, e, "motion", "step_m",
                       "the step from x0 %.4g m leaves the stroke 0..%.4g m", x0, stroke);
        break;
    case SCEN_PROFILE_RECIPROCAL: {
        TRY(conf_double(c, "motion", "distance_m", &m->distance_m, e));
        TRY(get_d(s, "motion", "velocity_mps", &m->velocity_mps, 1e-9, 100, e));
        TRY(get_d(s, "motion", "accel_time_s", &m->accel_time_s, 1e-6, 1e6, e));
        TRY(get_d(s, "motion", "dwell_s", &m->dwell_s, 0, 1e6, e));
        long v = m->cycles;
        TRY(get_i(s, "motion", "cycles", &v, 1, 1000000, e));
        m->cycles = (int)v;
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
    }
    case SCEN_PROFILE_SINE:
        TRY(get_pos(s, "motion", "amplitude_m", &m->amplitude_m, e));
        TRY(get_d(s, "motion", "period_s", &m->period_s, 1e-4, 1e9, e));
        if (x0 - m->amplitude_m < 0 || x0 + m->amplitude_m > stroke)
            return bad(s, e, "motion", "amplitude_m",
                       "x0 %.4g m +- the amplitude leaves the stroke 0..%.4g m", x0, stroke);
        break;
    }
    return 0;
}

static int load_fault(struct scenario *s, const char *sec, struct scen_fault *f,
                      struct hil_err *e)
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
        return hil_err_set(e, -EINVAL,
                           "%s: [%s]: a fault section is [fault.NAME] with a name of "
                           "1 to %zu characters",
                           en ? en->origin : s->path, sec, sizeof f->name - 1);
    }
    snprintf(f->name, sizeof f->name, "%s", name);
    f->end_s = -1;
    f->channel = SCEN_CH_BOTH;
    int k = -1;
    TRY(conf_enum(c, sec, "kind", kinds, &k, e));
    if (k < 0)
        return hil_err_set(e, -EINVAL, "%s: [%s]: no kind (one of collision, saturation, "
                                       "encoder_loss, delay, noise, dropout, stuck)",
                           s->path, sec);
    f->kind = (enum scen_fault_kind)k;
    TRY(get_d(s, sec, "start_s", &f->start_s, 0, 1e9, e));
    TRY(conf_double(c, sec, "end_s", &f->end_s, e));
    if (conf_find(c, sec, "end_s") && !(f->end_s > f->start_s))
        return bad(s, e, sec, "end_s", "must be after start_s (%g)", f->start_s);
    bool feedback = f->kind >= SCEN_FAULT_ENCODER_LOSS;
    if (feedback) {
        int ch = f->channel;
        if (f->kind == SCEN_FAULT_DELAY)
            ch = SCEN_CH_SCALE; /* the paper delays the separate detector's signal */
        TRY(conf_enum(c, sec, "channel", channels, &ch, e));
        if (ch == 0)
            return bad(s, e, sec, "channel", "expected motor, scale or both");
        f->channel = (enum scen_channel)ch;
    }
    switch (f->kind) {
    case SCEN_FAULT_SATURATION:
        f->limit_v = 5;
        TRY(get_d(s, sec, "limit_v", &f->limit_v, 1e-6, 1e3, e));
        break;
    case SCEN_FAULT_DELAY: {
        TRY(get_d(s, sec, "delay_ms", &f->delay_ms, 0, 1000, e));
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
        break;
    }
    case SCEN_FAULT_NOISE:
        f->sigma_m = 1e-6;
        TRY(get_d(s, sec, "sigma_m", &f->sigma_m, 1e-12, 1, e));
        break;
    case SCEN_FAULT_DROPOUT:
        f->p = 0.01;
        TRY(get_d(s, sec, "p", &f->p, 0, 1, e));
        break;
    default:
        break;
    }
    return 0;
}

int scenario_plant_params(struct conf *c, struct conf *extra, struct plant_params *p,
                          struct hil_err *e)
{
    char path[512] = "params/paper.ini";
    const struct conf_entry *en = c ? conf_find(c, "plant", "params") : NULL;
    if (en)
        conf_path(c, en, path, sizeof path);
    int rc = plant_params_load(p, path, e);
    if (rc < 0) {
        if (en)
            hil_err_prefix(e, rc, "%s: [plant] params", en->origin);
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
static int check_plant(struct scenario *s, struct hil_err *e)
{
    int rc = plant_params_plausible(&s->plant, e);
    if (rc < 0)
        return rc;
    struct plant *pl = malloc(sizeof *pl);
    if (!pl)
        return hil_err_set(e, -ENOMEM, "out of memory");
    rc = plant_init(pl, &s->plant, 1.0 / s->bench.plant_hz, e);
    free(pl);
    return rc;
}

int scenario_load(struct scenario *s, const char *path, char *const *sets, int nsets,
                  struct hil_err *e)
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
        (rc = check_plant(s, e)) < 0 || (rc = load_iod(s, e)) < 0 ||
        (rc = load_ctrl(s, e)) < 0 || (rc = load_motion(s, e)) < 0)
        goto fail;
    char names[SCEN_MAX_FAULTS + 1][64];
    size_t nf = conf_sections(&s->conf, "fault.", names, SCEN_MAX_FAULTS + 1);
    if (nf > SCEN_MAX_FAULTS) {
        rc = hil_err_set(e, -EINVAL, "%s: more than %d [fault.*] sections", path,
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

uint32_t scenario_horizon(const struct scenario *s, const char **why)
{
    const char *w;
    uint32_t h = 1;
    if (!s->bench.lookahead)
        w = "per frame ([bench] lookahead = off)";
    else if (s->iod.driver != SCEN_DRV_SHMWIRE || s->ctrl.driver != SCEN_DRV_SHMWIRE)
        w = "per frame (the socketcan and lcm drivers are paced a frame at a time)";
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

int scenario_write(const struct scenario *s, FILE *f, const char *params_file)
{
    const struct scen_bench *b = &s->bench;
    fprintf(f, "; resolved from %s: every value, with where it came from\n\n[bench]\n", s->path);
    W_S("bench", "mode", modes[b->mode - 1]);
    W_I("bench", "frame_hz", b->frame_hz);
    W_I("bench", "plant_hz", b->plant_hz);
    W_D("bench", "duration_s", b->duration_s);
    W_I("bench", "seed", b->seed);
    W_S("bench", "wait", shm_wait_name(b->wait));
    W_D("bench", "spin_us", b->spin_ns / 1000.0);
    W_I("bench", "rt_prio", b->rt_prio);
    W_S("bench", "rt_pin", b->rt_pin ? "on" : "off");
    W_S("bench", "lookahead", b->lookahead ? "on" : "off");
    W_S("bench", "plant_daemon", b->plant_daemon);

    fprintf(f, "\n[plant]\n");
    fprintf(f, "params = %s ; resolved from %s and the [plant] overrides\n", params_file,
            s->params_path);

    const struct scen_iod *o = &s->iod;
    fprintf(f, "\n[iod]\n");
    W_S("iod", "driver", drivers[o->driver]);
    W_D("iod", "adc_range_v", o->adc_range_v);
    W_I("iod", "adc_bits", o->adc_bits);
    W_D("iod", "adc_noise_v", o->adc_noise_v);
    W_D("iod", "enc_res_m", o->enc_res_m);
    W_D("iod", "edge_rate_hz", o->edge_rate_hz);
    W_S("iod", "can_if", o->can_if);
    W_I("iod", "can_node", o->can_node);
    W_S("iod", "lcm_url", o->lcm_url);
    W_I("iod", "hold_frames", o->hold_frames);

    const struct scen_ctrl *k = &s->ctrl;
    fprintf(f, "\n[controller]\n");
    W_S("controller", "driver", drivers[k->driver]);
    W_S("controller", "loop", loops[k->loop]);
    W_D("controller", "kp", k->kp);
    W_D("controller", "kv", k->kv);
    W_D("controller", "ki", k->ki);
    W_D("controller", "kvff", k->kvff);
    W_D("controller", "kaff", k->kaff);
    W_I("controller", "servo_frames", k->servo_frames);
    W_D("controller", "fe_limit_m", k->fe_limit_m);
    W_D("controller", "u_max_v", k->u_max_v);
    W_D("controller", "vel_filter_s", k->vel_filter_s);

    const struct scen_motion *m = &s->motion;
    fprintf(f, "\n[motion]\n");
    W_S("motion", "profile", profiles[m->profile]);
    W_D("motion", "start_s", m->start_s);
    if (m->profile == SCEN_PROFILE_STEP)
        W_D("motion", "step_m", m->step_m);
    if (m->profile == SCEN_PROFILE_RECIPROCAL) {
        W_D("motion", "distance_m", m->distance_m);
        W_D("motion", "velocity_mps", m->velocity_mps);
        W_D("motion", "accel_time_s", m->accel_time_s);
        W_D("motion", "dwell_s", m->dwell_s);
        W_I("motion", "cycles", m->cycles);
    }
    if (m->profile == SCEN_PROFILE_SINE) {
        W_D("motion", "amplitude_m", m->amplitude_m);
        W_D("motion", "period_s", m->period_s);
    }
    for (int i = 0; i < s->nfaults; i++) {
        const struct scen_fault *ft = &s->faults[i];
        char sec[64];
        snprintf(sec, sizeof sec, "fault.%s", ft->name);
        fprintf(f, "\n[%s]\n", sec);
        W_S(sec, "kind", kinds[ft->kind]);
        W_D(sec, "start_s", ft->start_s);
        if (ft->end_s >= 0)
            W_D(sec, "end_s", ft->end_s);
        if (ft->kind >= SCEN_FAULT_ENCODER_LOSS)
            W_S(sec, "channel", channels[ft->channel]);
        if (ft->kind == SCEN_FAULT_SATURATION)
            W_D(sec, "limit_v", ft->limit_v);
        if (ft->kind == SCEN_FAULT_DELAY)
            W_D(sec, "delay_ms", ft->delay_ms);
        if (ft->kind == SCEN_FAULT_NOISE)
            W_D(sec, "sigma_m", ft->sigma_m);
        if (ft->kind == SCEN_FAULT_DROPOUT)
            W_D(sec, "p", ft->p);
    }
    return ferror(f) ? -EIO : 0;
}

void scenario_free(struct scenario *s)
{
    conf_free(&s->conf);
}
