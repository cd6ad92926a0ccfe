/* indsim: writes a "measured" record of a feed-drive axis from the independent simulator
 * (tools/eval/indsim.h); see --help and tools/eval/indsim.md. */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "tools/eval/indsim.h"

static void usage(FILE *f)
{
    fputs(
        "usage: indsim --out FILE.csv [options]\n"
        "\n"
        "Simulates a ball-screw axis under closed-loop control with a model written\n"
        "independently of plant/, and writes t_s,u_V,x_motor_m,x_table_m,x_ref_m\n"
        "(docs/doctor.md section 1), and x_table_true_m with --ref or --true-table.\n"
        "\n"
        "  --out FILE.csv        the record\n"
        "  --preset paper|emps   paper (default): params/paper.ini, 10 kHz, 30 s, PID, sine;\n"
        "                        emps: a stand-in for the EMPS benchmark (1 kHz, 25 s, PD,\n"
        "                        motor only). Applied first; later options override it\n"
        "  --truth PARAMS.ini    the physical truth (default params/paper.ini; emps built in)\n"
        "  --set key=value       override a params key (bare: --set backlash=on), repeatable\n"
        "  --write-truth FILE    write the truth as a complete params file\n"
        "  --write-base FILE     emps: the truth without coulomb, stribeck, viscous, offset\n"
        "  --rate HZ             sample rate, 500 .. 100000 (10000)\n"
        "  --duration S          record length (30)\n"
        "  --seed N              noise seed (1)\n"
        "  --friction lugre|tanh|switch   friction law (lugre)\n"
        "  --lugre-z-m M         LuGre pre-sliding displacement at break-away (1e-7)\n"
        "  --lugre-zeta Z        LuGre bristle damping ratio (1: critical)\n"
        "  --tanh-eps-mps V      tanh velocity scale (1e-6)\n"
        "  --switch-dv-mps V     Karnopp stick band (1e-5)\n"
        "  --stepper rkf45|rkck|rk8pd    GSL adaptive Runge-Kutta pair (rkf45)\n"
        "  --tol-scale S         multiply the integrator's error tolerances (1)\n"
        "  --controller pid|ppi|pd|ctrld  (pid); ctrld: the bench's cascade (ctrld/ctrl.h)\n"
        "  --ctrl-hz HZ          controller rate, a whole fraction of --rate (--rate)\n"
        "  --bw-hz HZ            controller bandwidth (20)\n"
        "  --kp K --kv K         position gain 1/s, velocity gain V s/m of pd (from\n"
        "                        --bw-hz) and of ctrld (70.63, 200)\n"
        "  --ki K --kvff F --kaff A   ctrld: velocity integral 1/s (51.53), velocity\n"
        "                        feedforward (0.7995), acceleration ff V s^2/m (0)\n"
        "  --servo-frames N      ctrld: samples per servo cycle (2)\n"
        "  --vel-filter-s S      ctrld: velocity feedback filter time constant (0: none)\n"
        "  --loop semi|full      ctrld: position from the motor encoder or the scale (semi)\n"
        "  --no-ff               pid without feedforward\n"
        "  --ref FILE.csv        the reference: t_s,x_ref_m,v_ref_mps,a_ref_mps2 at --rate\n"
        "                        from 0; sets the length and the start (x0_m); implies\n"
        "                        --true-table\n"
        "  --true-table          append x_table_true_m (exact table position)\n"
        "  --profile sine|trapezoid|multi|emps   reference (sine)\n"
        "  --amplitude-m M --period-s S --start-s S   sine (0.005, 1, 0.1)\n"
        "  --distance-m M        trapezoid move length (0.01)\n"
        "  --speeds V,V,...      trapezoid/emps speeds, m/s (0.002,0.005,0.01,0.02,0.04)\n"
        "  --accel-mps2 A --dwell-s S     moves (0.5, 0.2)\n"
        "  --one-sensor none|empty|equal|both   motor only: no x_table_m column,\n"
        "                        empty fields, or a copy of x_motor_m; both: the scale too\n"
        "  --motor-noise-m M --scale-noise-m M   encoder noise RMS (2e-9, 2e-8)\n"
        "  --adc-noise-v V --adc-bits N   command ADC (0.002, 16; 0 bits: none)\n"
        "  --jitter-ns NS        timestamp jitter (0) --jitter-dist gauss|uniform\n"
        "  --emps-fc-asym A      emps truth: Fc+ = Fc (1 + A), Fc- = Fc (1 - A)\n"
        "  --quiet               no summary on stdout\n"
        "  --help\n"
        "\n"
        "examples:\n"
        "  indsim --out m.csv\n"
        "  indsim --out m.csv --set backlash=on --set backlash_m=5e-6 --rate 1000\n"
        "  indsim --out m.csv --friction switch --controller ppi --profile multi\n"
        "  indsim --preset emps --out emps.csv --write-truth t.ini --write-base b.ini\n"
        "  indsim --out x.csv --controller ctrld --ref ref_x.csv --loop full\n",
        f);
}

enum {
    OPT_TRUTH = 256,
    OPT_SET,
    OPT_RATE,
    OPT_DURATION,
    OPT_SEED,
    OPT_FRICTION,
    OPT_CONTROLLER,
    OPT_PROFILE,
    OPT_ONE,
    OPT_JITTER,
    OPT_JITTER_DIST,
    OPT_PRESET,
    OPT_WTRUTH,
    OPT_WBASE,
    OPT_LUGRE,
    OPT_TANH,
    OPT_SWITCH,
    OPT_STEPPER,
    OPT_CTRL_HZ,
    OPT_BW,
    OPT_KP,
    OPT_KV,
    OPT_NOFF,
    OPT_AMP,
    OPT_PERIOD,
    OPT_START,
    OPT_DIST,
    OPT_SPEEDS,
    OPT_ACCEL,
    OPT_DWELL,
    OPT_MNOISE,
    OPT_SNOISE,
    OPT_ANOISE,
    OPT_ABITS,
    OPT_ASYM,
    OPT_ZETA,
    OPT_TOL,
    OPT_QUIET,
    OPT_KI,
    OPT_KVFF,
    OPT_KAFF,
    OPT_SERVO,
    OPT_VFILT,
    OPT_LOOP,
    OPT_REF,
    OPT_TRUE_TABLE,
    OPT_HELP
};

static const struct option longopts[] = {
    {"out", required_argument, NULL, 'o'},
    {"truth", required_argument, NULL, OPT_TRUTH},
    {"set", required_argument, NULL, OPT_SET},
    {"rate", required_argument, NULL, OPT_RATE},
    {"duration", required_argument, NULL, OPT_DURATION},
    {"seed", required_argument, NULL, OPT_SEED},
    {"friction", required_argument, NULL, OPT_FRICTION},
    {"controller", required_argument, NULL, OPT_CONTROLLER},
    {"profile", required_argument, NULL, OPT_PROFILE},
    {"one-sensor", required_argument, NULL, OPT_ONE},
    {"jitter-ns", required_argument, NULL, OPT_JITTER},
    {"jitter-dist", required_argument, NULL, OPT_JITTER_DIST},
    {"preset", required_argument, NULL, OPT_PRESET},
    {"write-truth", required_argument, NULL, OPT_WTRUTH},
    {"write-base", required_argument, NULL, OPT_WBASE},
    {"lugre-z-m", required_argument, NULL, OPT_LUGRE},
    {"lugre-zeta", required_argument, NULL, OPT_ZETA},
    {"tol-scale", required_argument, NULL, OPT_TOL},
    {"tanh-eps-mps", required_argument, NULL, OPT_TANH},
    {"switch-dv-mps", required_argument, NULL, OPT_SWITCH},
    {"stepper", required_argument, NULL, OPT_STEPPER},
    {"ctrl-hz", required_argument, NULL, OPT_CTRL_HZ},
    {"bw-hz", required_argument, NULL, OPT_BW},
    {"kp", required_argument, NULL, OPT_KP},
    {"kv", required_argument, NULL, OPT_KV},
    {"no-ff", no_argument, NULL, OPT_NOFF},
    {"amplitude-m", required_argument, NULL, OPT_AMP},
    {"period-s", required_argument, NULL, OPT_PERIOD},
    {"start-s", required_argument, NULL, OPT_START},
    {"distance-m", required_argument, NULL, OPT_DIST},
    {"speeds", required_argument, NULL, OPT_SPEEDS},
    {"accel-mps2", required_argument, NULL, OPT_ACCEL},
    {"dwell-s", required_argument, NULL, OPT_DWELL},
    {"motor-noise-m", required_argument, NULL, OPT_MNOISE},
    {"scale-noise-m", required_argument, NULL, OPT_SNOISE},
    {"adc-noise-v", required_argument, NULL, OPT_ANOISE},
    {"adc-bits", required_argument, NULL, OPT_ABITS},
    {"emps-fc-asym", required_argument, NULL, OPT_ASYM},
    {"quiet", no_argument, NULL, OPT_QUIET},
    {"ki", required_argument, NULL, OPT_KI},
    {"kvff", required_argument, NULL, OPT_KVFF},
    {"kaff", required_argument, NULL, OPT_KAFF},
    {"servo-frames", required_argument, NULL, OPT_SERVO},
    {"vel-filter-s", required_argument, NULL, OPT_VFILT},
    {"loop", required_argument, NULL, OPT_LOOP},
    {"ref", required_argument, NULL, OPT_REF},
    {"true-table", no_argument, NULL, OPT_TRUE_TABLE},
    {"help", no_argument, NULL, OPT_HELP},
    {NULL, 0, NULL, 0},
};

static const char *opt_name(int c)
{
    for (const struct option *o = longopts; o->name; o++)
        if (o->val == c)
            return o->name;
    return "?";
}

/* A finite number, whole argument, in [lo, hi]. */
static int num(int c, const char *arg, double lo, double hi, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(arg, &end);
    if (end == arg || *end || errno == ERANGE || !isfinite(v) || v < lo || v > hi) {
        fprintf(stderr, "indsim: --%s '%s': expected a number in %g .. %g\n", opt_name(c), arg,
                lo, hi);
        return -1;
    }
    *out = v;
    return 0;
}

/* Index of arg in the NULL-terminated choices, or -1 with a message. */
static int choice(int c, const char *arg, const char *const *choices)
{
    for (int i = 0; choices[i]; i++)
        if (strcmp(arg, choices[i]) == 0)
            return i;
    fprintf(stderr, "indsim: --%s '%s': expected one of", opt_name(c), arg);
    for (int i = 0; choices[i]; i++)
        fprintf(stderr, "%s%s", i ? "|" : " ", choices[i]);
    fputc('\n', stderr);
    return -1;
}

static int speeds(const char *arg, struct indsim_opts *o)
{
    char tmp[512];
    snprintf(tmp, sizeof tmp, "%s", arg);
    o->nspeeds = 0;
    for (char *save, *tok = strtok_r(tmp, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        if (o->nspeeds == INDSIM_MAX_SPEEDS) {
            fprintf(stderr, "indsim: --speeds: at most %d speeds\n", INDSIM_MAX_SPEEDS);
            return -1;
        }
        if (num(OPT_SPEEDS, tok, 1e-6, 1.0, &o->speeds_mps[o->nspeeds]) < 0)
            return -1;
        o->nspeeds++;
    }
    if (o->nspeeds == 0) {
        fprintf(stderr, "indsim: --speeds '%s': expected V,V,... in m/s\n", arg);
        return -1;
    }
    return 0;
}

/* What the command line asks beyond the run's options. */
struct cmdline {
    const char *out, *wtruth, *wbase;
    int quiet, duration_given;
};

/* Takes option c's value into o when c is a plain number: 0 taken, -1 refused (said on
 * stderr), 1 not a number option. */
static int take_number(int c, const char *arg, struct indsim_opts *o)
{
    const struct {
        int c;
        double lo, hi;
        double *dst;
    } nums[] = {
        {OPT_RATE, 500, 100000, &o->rate_hz},
        {OPT_DURATION, 1e-3, 3600, &o->duration_s},
        {OPT_JITTER, 0, 1e6, &o->jitter_ns},
        {OPT_LUGRE, 1e-10, 1e-4, &o->lugre_z_break_m},
        {OPT_ZETA, 0, 10, &o->lugre_zeta},
        {OPT_TOL, 1e-4, 1e3, &o->tol_scale},
        {OPT_TANH, 1e-9, 1e-2, &o->tanh_eps_mps},
        {OPT_SWITCH, 1e-9, 1e-2, &o->switch_dv_mps},
        {OPT_CTRL_HZ, 1, 100000, &o->ctrl_hz},
        {OPT_BW, 0.1, 1000, &o->bw_hz},
        {OPT_KP, 1e-3, 1e5, &o->pd_kp},
        {OPT_KV, 1e-3, 1e6, &o->pd_kv},
        {OPT_KI, 0, 1e5, &o->ctrld.ki},
        {OPT_KVFF, -10, 10, &o->ctrld.kvff},
        {OPT_KAFF, -1e3, 1e3, &o->ctrld.kaff},
        {OPT_VFILT, 0, 1, &o->ctrld.vel_filter_s},
        {OPT_AMP, 0, 1, &o->amplitude_m},
        {OPT_PERIOD, 1e-3, 1e4, &o->period_s},
        {OPT_START, 0, 3600, &o->start_s},
        {OPT_DIST, 1e-6, 1, &o->distance_m},
        {OPT_ACCEL, 1e-4, 100, &o->accel_mps2},
        {OPT_DWELL, 0, 3600, &o->dwell_s},
        {OPT_MNOISE, 0, 1e-3, &o->motor_noise_m},
        {OPT_SNOISE, 0, 1e-3, &o->scale_noise_m},
        {OPT_ANOISE, 0, 1, &o->adc_noise_v},
        {OPT_ASYM, -0.5, 0.5, &o->emps_fc_asym},
    };
    for (size_t k = 0; k < sizeof nums / sizeof nums[0]; k++) {
        if (nums[k].c != c)
            continue;
        if (num(c, arg, nums[k].lo, nums[k].hi, nums[k].dst) < 0)
            return -1;
        /* pd's gains are ctrld's too: one --kp, --kv sets whichever controller runs. */
        if (c == OPT_KP)
            o->ctrld.kp = o->pd_kp;
        if (c == OPT_KV)
            o->ctrld.kv = o->pd_kv;
        return 0;
    }
    return 1;
}

/* A whole number, whole argument, in [lo, hi], or -1 with a message naming option c. */
static int whole(int c, const char *arg, double lo, double hi, double *out)
{
    if (num(c, arg, lo, hi, out) < 0)
        return -1;
    if (*out != floor(*out)) {
        fprintf(stderr, "indsim: --%s '%s': expected a whole number\n", opt_name(c), arg);
        return -1;
    }
    return 0;
}

/* Takes option c's value into o when c takes a whole number: 0, -1 or 1 as take_number. */
static int take_whole(int c, const char *arg, struct indsim_opts *o)
{
    double v;
    switch (c) {
    case OPT_SEED:
        if (whole(c, arg, 0, 9007199254740992.0, &v) < 0)
            return -1;
        o->seed = (uint64_t)v;
        return 0;
    case OPT_SERVO:
        if (whole(c, arg, 1, 1000, &v) < 0)
            return -1;
        o->ctrld.servo_frames = (int)v;
        return 0;
    case OPT_ABITS:
        if (whole(c, arg, 0, 24, &v) < 0)
            return -1;
        o->adc_bits = (int)v;
        return 0;
    default:
        return 1;
    }
}

/* Takes option c's value into o when c picks one of a list: 0, -1 or 1 as take_number. */
static int take_choice(int c, const char *arg, struct indsim_opts *o)
{
    static const char *const frictions[] = {"lugre", "tanh", "switch", NULL};
    static const char *const controllers[] = {"pid", "ppi", "pd", "ctrld", NULL};
    static const char *const loops[] = {"semi", "full", NULL};
    static const char *const profiles[] = {"sine", "trapezoid", "multi", "emps", NULL};
    /* In enum indsim_sensors' order; "both" undoes a preset's choice. */
    static const char *const ones[] = {"both", "none", "empty", "equal", NULL};
    static const char *const dists[] = {"gauss", "uniform", NULL};
    static const char *const steppers[] = {"rkf45", "rkck", "rk8pd", NULL};
    int i = 0;
    switch (c) {
    case OPT_FRICTION:
        if ((i = choice(c, arg, frictions)) >= 0)
            o->friction = (enum indsim_friction)i;
        break;
    case OPT_CONTROLLER:
        if ((i = choice(c, arg, controllers)) >= 0)
            o->controller = (enum indsim_controller)i;
        break;
    case OPT_PROFILE:
        if ((i = choice(c, arg, profiles)) >= 0)
            o->profile = (enum indsim_profile)i;
        break;
    case OPT_ONE:
        if ((i = choice(c, arg, ones)) >= 0)
            o->sensors = (enum indsim_sensors)i;
        break;
    case OPT_JITTER_DIST:
        if ((i = choice(c, arg, dists)) >= 0)
            o->jitter = (enum indsim_jitter)i;
        break;
    case OPT_STEPPER:
        if ((i = choice(c, arg, steppers)) >= 0)
            o->stepper = (enum indsim_stepper)i;
        break;
    case OPT_LOOP:
        if ((i = choice(c, arg, loops)) >= 0)
            o->ctrld.loop = (enum indsim_loop)i;
        break;
    default:
        return 1;
    }
    return i < 0 ? -1 : 0;
}

/* Takes every other option (paths, flags, --set, --speeds) into o or cl: 0 taken, -1
 * refused or unknown (said on stderr). */
static int take_other(int c, const char *arg, struct indsim_opts *o, struct cmdline *cl)
{
    switch (c) {
    case 'o':
        cl->out = arg;
        return 0;
    case OPT_TRUTH:
        o->truth_path = arg;
        return 0;
    case OPT_SET:
        if (o->nsets == INDSIM_MAX_SETS) {
            fprintf(stderr, "indsim: --set: at most %d overrides\n", INDSIM_MAX_SETS);
            return -1;
        }
        o->sets[o->nsets++] = arg;
        return 0;
    case OPT_PRESET:
        return 0;
    case OPT_WTRUTH:
        cl->wtruth = arg;
        return 0;
    case OPT_WBASE:
        cl->wbase = arg;
        return 0;
    case OPT_REF:
        o->ref_path = arg;
        o->true_table = true;
        return 0;
    case OPT_TRUE_TABLE:
        o->true_table = true;
        return 0;
    case OPT_NOFF:
        o->feedforward = false;
        return 0;
    case OPT_SPEEDS:
        return speeds(arg, o);
    case OPT_QUIET:
        cl->quiet = 1;
        return 0;
    default:
        fprintf(stderr, "indsim: try --help\n");
        return -1;
    }
}

/* Applies --preset (the last one given) before anything else, so that every other option
 * overrides it wherever it stands; answers --help. -1: go on; else the exit status. */
static int take_preset(int argc, char **argv, struct indsim_opts *o)
{
    struct hb_err e = {0};
    int c;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "o:", longopts, NULL)) != -1) {
        if (c == OPT_HELP) {
            usage(stdout);
            return 0;
        }
        if (c == OPT_PRESET && indsim_preset(o, optarg, &e) < 0) {
            fprintf(stderr, "indsim: --%s\n", e.msg);
            return 1;
        }
    }
    opterr = 1;
    optind = 0;
    return -1;
}

/* Refuses a command line whose options disagree: 0, or -1 with the reason on stderr. */
static int check_cmdline(const struct indsim_opts *o, const struct cmdline *cl)
{
    if (o->ref_path && cl->duration_given) {
        fprintf(stderr, "indsim: --duration: the reference file %s sets the record's length\n",
                o->ref_path);
        return -1;
    }
    if (!cl->out && !cl->wtruth && !cl->wbase) {
        fprintf(stderr, "indsim: --out FILE.csv is required (try --help)\n");
        return -1;
    }
    if (cl->wbase && o->preset != INDSIM_PRESET_EMPS) {
        fprintf(stderr, "indsim: --write-base: only with --preset emps (the paper axis's "
                        "bases are the evaluation's own)\n");
        return -1;
    }
    return 0;
}

/* Parses the command line into o and cl, the preset first. -1: go on and run; else the
 * exit status (0 after --help). */
static int parse(int argc, char **argv, struct indsim_opts *o, struct cmdline *cl)
{
    int c, rc = take_preset(argc, argv, o);
    if (rc >= 0)
        return rc;
    while ((c = getopt_long(argc, argv, "o:", longopts, NULL)) != -1) {
        if ((rc = take_number(c, optarg, o)) > 0 && (rc = take_whole(c, optarg, o)) > 0 &&
            (rc = take_choice(c, optarg, o)) > 0)
            rc = take_other(c, optarg, o, cl);
        if (rc < 0)
            return 1;
        if (c == OPT_DURATION)
            cl->duration_given = 1;
    }
    if (optind < argc) {
        fprintf(stderr, "indsim: unexpected argument '%s' (try --help)\n", argv[optind]);
        return 1;
    }
    return check_cmdline(o, cl) < 0 ? 1 : -1;
}

/* Writes the truth (--write-truth) and emps's base (--write-base) as params files: 0, or
 * -1 with the reason on stderr. */
static int write_truths(const struct indsim_opts *o, const struct cmdline *cl)
{
    struct hb_err e = {0};
    struct indsim_truth t;
    if (indsim_truth_resolve(o, &t, &e) < 0) {
        fprintf(stderr, "indsim: %s\n", e.msg);
        return -1;
    }
    if (cl->wtruth &&
        indsim_truth_write(&t, cl->wtruth, "The truth indsim simulated (tools/eval/indsim.h).",
                           &e) < 0) {
        fprintf(stderr, "indsim: %s\n", e.msg);
        return -1;
    }
    if (cl->wbase) {
        t.coulomb = t.stribeck = t.viscous = t.offset_force = false;
        if (indsim_truth_write(&t, cl->wbase,
                               "The base hil doctor starts from: indsim's EMPS truth with\n"
                               "coulomb, stribeck, viscous and offset_force switched off.",
                               &e) < 0) {
            fprintf(stderr, "indsim: %s\n", e.msg);
            return -1;
        }
    }
    return 0;
}

/* Simulates the record into cl->out and, unless --quiet, says how it went: the exit
 * status. */
static int run(const struct indsim_opts *o, const struct cmdline *cl)
{
    struct hb_err e = {0};
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    struct indsim_stats st;
    int64_t rows = indsim_run_stats(o, cl->out, &st, &e);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    if (rows < 0) {
        fprintf(stderr, "indsim: %s\n", e.msg);
        return 1;
    }
    if (!cl->quiet)
        printf("indsim: %s: %lld rows; following error peak %.2f um, rms %.2f um; |u| peak "
               "%.3f V, %lld saturated; stuck %.1f %%; %llu steps (%llu rejected); %.2f s\n",
               cl->out, (long long)rows, st.fe_peak_m * 1e6, st.fe_rms_m * 1e6, st.u_peak_v,
               (long long)st.saturated, 100 * st.stuck_fraction, (unsigned long long)st.steps,
               (unsigned long long)st.rejected,
               (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec));
    return 0;
}

int main(int argc, char **argv)
{
    struct indsim_opts o = indsim_defaults();
    struct cmdline cl = {0};
    int rc = parse(argc, argv, &o, &cl);
    if (rc >= 0)
        return rc;
    if ((cl.wtruth || cl.wbase) && write_truths(&o, &cl) < 0)
        return 1;
    return cl.out ? run(&o, &cl) : 0;
}
