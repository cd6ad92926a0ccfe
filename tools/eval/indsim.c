/* indsim: the independent feed-drive simulator (indsim.h has the model). */
#include "tools/eval/indsim.h"

#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>
#include <ini.h>

#include "common/rng.h"

#define U_MAX_V 10.0

/* Keeps indsim's noise apart from other generators given the same --seed. */
#define SEED_SALT 0x696e6473696d3031ull
enum { STREAM_JITTER = RNG_STREAM_USER + 1 };

/* ---------------------------------------------------------------- the truth's keys */

enum key_kind { KEY_BOOL, KEY_DOUBLE, KEY_LONG };

struct key {
    const char *name, *section;
    enum key_kind kind;
    size_t off;
};

/* clang-format off */
#define KB(sec, k) {#k, sec, KEY_BOOL, offsetof(struct indsim_truth, k)}
#define KD(sec, k) {#k, sec, KEY_DOUBLE, offsetof(struct indsim_truth, k)}
#define KL(sec, k) {#k, sec, KEY_LONG, offsetof(struct indsim_truth, k)}
/* clang-format on */

/* One table for loading, overriding and writing, in params/paper.ini's order. */
static const struct key keys[] = {
    KD("drive", kt_nm_per_v),
    KD("drive", lead_m),
    KD("mechanics", mass_kg),
    KD("mechanics", stroke_m),
    KD("mechanics", x0_m),
    KB("mechanics", endstops),
    KB("friction", coulomb),
    KB("friction", stribeck),
    KB("friction", viscous),
    KB("friction", friction_asymmetry),
    KD("friction", fc_pos_n),
    KD("friction", fc_neg_n),
    KD("friction", fs_pos_n),
    KD("friction", fs_neg_n),
    KD("friction", vs_pos_mps),
    KD("friction", vs_neg_mps),
    KD("friction", muv_pos_nspm),
    KD("friction", muv_neg_nspm),
    KB("deflection", compliance),
    KD("deflection", c1_per_n),
    KD("deflection", c2_m_per_n),
    KD("deflection", lt_m),
    KB("encoders", quantisation),
    KL("encoders", motor_counts_per_rev),
    KD("encoders", scale_res_m),
    KB("effects", backlash),
    KD("effects", backlash_m),
    KB("effects", cogging),
    KD("effects", cogging_n),
    KD("effects", cogging_per_rev),
    KD("effects", cogging_phase_rad),
    KB("effects", lead_error),
    KD("effects", lead_error_m),
    KD("effects", lead_error_period_m),
    KD("effects", lead_error_phase_rad),
    KB("effects", offset_force),
    KD("effects", offset_force_n),
    KB("effects", feedback_delay),
    KD("effects", scale_delay_s),
};
#define NKEYS (sizeof keys / sizeof keys[0])

static const struct key *key_find(const char *name)
{
    for (size_t i = 0; i < NKEYS; i++)
        if (strcmp(keys[i].name, name) == 0)
            return &keys[i];
    return NULL;
}

static int parse_bool(const char *s, bool *out)
{
    static const char *const on[] = {"on", "true", "yes", "1"}, *const off[] = {"off", "false",
                                                                                "no", "0"};
    for (size_t i = 0; i < 4; i++) {
        if (strcasecmp(s, on[i]) == 0) {
            *out = true;
            return 0;
        }
        if (strcasecmp(s, off[i]) == 0) {
            *out = false;
            return 0;
        }
    }
    return -EINVAL;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    while (*end == ' ' || *end == '\t')
        end++;
    if (end == s || *end || errno == ERANGE || !isfinite(v))
        return -EINVAL;
    *out = v;
    return 0;
}

static int parse_long(const char *s, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    while (*end == ' ' || *end == '\t')
        end++;
    if (end == s || *end || errno == ERANGE)
        return -EINVAL;
    *out = v;
    return 0;
}

/* Stores value into the field of k; origin is "path:line" or "--set". */
static int key_store(struct indsim_truth *t, const struct key *k, const char *value,
                     const char *origin, struct hb_err *e)
{
    char *field = (char *)t + k->off;
    switch (k->kind) {
    case KEY_BOOL:
        if (parse_bool(value, (bool *)field) < 0)
            return hb_err_set(e, -EINVAL, "%s: %s = '%s': not on or off", origin, k->name,
                               value);
        return 0;
    case KEY_DOUBLE:
        if (parse_double(value, (double *)field) < 0)
            return hb_err_set(e, -EINVAL, "%s: %s = '%s': not a finite number", origin,
                               k->name, value);
        return 0;
    case KEY_LONG:
        if (parse_long(value, (long *)field) < 0)
            return hb_err_set(e, -EINVAL, "%s: %s = '%s': not an integer", origin, k->name,
                               value);
        return 0;
    }
    return -EINVAL;
}

struct load_ctx {
    struct indsim_truth *t;
    const char *path;
    FILE *f;
    int line;
    bool seen[NKEYS];
    int rc;
    struct hb_err *e;
};

/* Debian's inih does not pass line numbers to the handler; it calls the handler right
 * after reading the value's line, so a counting reader knows it. */
static char *load_read(char *str, int num, void *stream)
{
    struct load_ctx *c = stream;
    char *s = fgets(str, num, c->f);
    if (s)
        c->line++;
    return s;
}

static int load_handler(void *user, const char *section, const char *name, const char *value)
{
    struct load_ctx *c = user;
    char origin[300];
    snprintf(origin, sizeof origin, "%s:%d", c->path, c->line);
    const struct key *k = key_find(name);
    if (!k) {
        c->rc =
            hb_err_set(c->e, -EINVAL, "%s: unknown key '%s' (in [%s])", origin, name, section);
        return 0;
    }
    if (strcmp(section, k->section) != 0) {
        c->rc = hb_err_set(c->e, -EINVAL, "%s: key '%s' belongs in [%s], not [%s]", origin,
                            name, k->section, section);
        return 0;
    }
    size_t i = (size_t)(k - keys);
    if (c->seen[i]) {
        c->rc = hb_err_set(c->e, -EINVAL, "%s: duplicate key '%s'", origin, name);
        return 0;
    }
    c->seen[i] = true;
    c->rc = key_store(c->t, k, value, origin, c->e);
    return c->rc == 0;
}

int indsim_truth_load(struct indsim_truth *t, const char *path, struct hb_err *e)
{
    struct load_ctx c = {.t = t, .path = path, .e = e};
    memset(t, 0, sizeof *t);
    c.f = fopen(path, "r");
    if (!c.f)
        return hb_err_set(e, -errno, "%s: cannot open: %s", path, strerror(errno));
    int rc = ini_parse_stream(load_read, &c, load_handler, &c);
    fclose(c.f);
    if (c.rc < 0)
        return c.rc;
    if (rc != 0)
        return hb_err_set(e, -EINVAL, "%s:%d: not an INI line", path, rc);
    for (size_t i = 0; i < NKEYS; i++)
        if (!c.seen[i])
            return hb_err_set(e, -EINVAL, "%s: key '%s' missing from [%s]", path, keys[i].name,
                               keys[i].section);
    return 0;
}

int indsim_truth_set(struct indsim_truth *t, const char *assignment, struct hb_err *e)
{
    const char *eq = strchr(assignment, '=');
    char name[64];
    if (!eq || eq == assignment || (size_t)(eq - assignment) >= sizeof name)
        return hb_err_set(e, -EINVAL, "--set '%s': expected key=value", assignment);
    memcpy(name, assignment, (size_t)(eq - assignment));
    name[eq - assignment] = 0;
    const struct key *k = key_find(name);
    if (!k) {
        const char *dot = strrchr(name, '.');
        if (dot)
            return hb_err_set(
                e, -EINVAL, "--set '%s': unknown key '%s' (keys are bare, e.g. --set %s=...)",
                assignment, name, dot + 1);
        return hb_err_set(e, -EINVAL, "--set '%s': unknown key '%s'", assignment, name);
    }
    char origin[96];
    snprintf(origin, sizeof origin, "--set");
    return key_store(t, k, eq + 1, origin, e);
}

int indsim_truth_check(const struct indsim_truth *t, struct hb_err *e)
{
#define REQUIRE(cond, ...)                                                                     \
    do {                                                                                       \
        if (!(cond))                                                                           \
            return hb_err_set(e, -EINVAL, __VA_ARGS__);                                       \
    } while (0)
    REQUIRE(t->kt_nm_per_v > 0, "kt_nm_per_v = %g: must be > 0", t->kt_nm_per_v);
    REQUIRE(t->lead_m > 0, "lead_m = %g: must be > 0", t->lead_m);
    REQUIRE(t->mass_kg > 0, "mass_kg = %g: must be > 0", t->mass_kg);
    REQUIRE(t->stroke_m > 0, "stroke_m = %g: must be > 0", t->stroke_m);
    REQUIRE(t->x0_m >= 0 && t->x0_m <= t->stroke_m, "x0_m = %g: must lie in 0 .. stroke_m = %g",
            t->x0_m, t->stroke_m);
    REQUIRE(t->muv_pos_nspm >= 0, "muv_pos_nspm = %g: must be >= 0", t->muv_pos_nspm);
    REQUIRE(t->muv_neg_nspm >= 0, "muv_neg_nspm = %g: must be >= 0", t->muv_neg_nspm);
    if (t->stribeck) {
        REQUIRE(fabs(t->vs_pos_mps) > 0, "vs_pos_mps must not be 0 with stribeck on");
        REQUIRE(!t->friction_asymmetry || fabs(t->vs_neg_mps) > 0,
                "vs_neg_mps must not be 0 with stribeck and friction_asymmetry on");
        REQUIRE(t->coulomb || fabs(t->fs_pos_n) >= fabs(t->fc_pos_n),
                "fs_pos_n = %g: < |fc_pos_n| = %g with coulomb off: the friction would push",
                t->fs_pos_n, fabs(t->fc_pos_n));
        REQUIRE(t->coulomb || !t->friction_asymmetry || fabs(t->fs_neg_n) >= fabs(t->fc_neg_n),
                "fs_neg_n = %g: < |fc_neg_n| = %g with coulomb off: the friction would push",
                t->fs_neg_n, fabs(t->fc_neg_n));
    }
    if (t->compliance) {
        REQUIRE(t->lt_m > 0, "lt_m = %g: must be > 0", t->lt_m);
        /* The table solve is a fixed-point iteration on f C1; keep it a strong contraction
         * at the drive's largest force. */
        double fmax = U_MAX_V * t->kt_nm_per_v * 2 * M_PI / t->lead_m +
                      (t->cogging ? fabs(t->cogging_n) : 0);
        REQUIRE(fmax * fabs(t->c1_per_n) < 0.1,
                "c1_per_n = %g: times the largest screw force %g N must stay below 0.1",
                t->c1_per_n, fmax);
    }
    REQUIRE(t->motor_counts_per_rev >= 1, "motor_counts_per_rev = %ld: must be >= 1",
            t->motor_counts_per_rev);
    REQUIRE(t->scale_res_m > 0, "scale_res_m = %g: must be > 0", t->scale_res_m);
    REQUIRE(!t->backlash || t->backlash_m >= 0, "backlash_m = %g: must be >= 0", t->backlash_m);
    REQUIRE(!t->cogging || t->cogging_per_rev >= 0, "cogging_per_rev = %g: must be >= 0",
            t->cogging_per_rev);
    REQUIRE(!t->lead_error || t->lead_error_period_m > 0,
            "lead_error_period_m = %g: must be > 0", t->lead_error_period_m);
    /* The lead error must keep the table monotone in the nut, or the table would run
     * backwards through a forward move. */
    REQUIRE(!t->lead_error || 2 * M_PI * fabs(t->lead_error_m) / t->lead_error_period_m < 0.5,
            "lead_error_m = %g: over a period of %g m makes the screw non-monotone",
            t->lead_error_m, t->lead_error_period_m);
    REQUIRE(!t->feedback_delay || (t->scale_delay_s >= 0 && t->scale_delay_s <= 1),
            "scale_delay_s = %g: must lie in 0 .. 1 s", t->scale_delay_s);
    return 0;
#undef REQUIRE
}

/* Shortest of %.15g / %.17g that reads back exactly. */
static void fmt_double(char *buf, size_t n, double v)
{
    snprintf(buf, n, "%.15g", v);
    if (strtod(buf, NULL) != v)
        snprintf(buf, n, "%.17g", v);
}

int indsim_truth_write(const struct indsim_truth *t, const char *path, const char *comment,
                       struct hb_err *e)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return hb_err_set(e, -errno, "%s: cannot create: %s", path, strerror(errno));
    if (comment) {
        /* One "; " per line of the comment. */
        const char *p = comment;
        while (*p) {
            const char *nl = strchr(p, '\n');
            size_t len = nl ? (size_t)(nl - p) : strlen(p);
            fprintf(f, "; %.*s\n", (int)len, p);
            p += len + (nl ? 1 : 0);
        }
    }
    const char *section = "";
    for (size_t i = 0; i < NKEYS; i++) {
        const struct key *k = &keys[i];
        if (strcmp(k->section, section) != 0) {
            fprintf(f, "%s[%s]\n", i ? "\n" : (comment ? "\n" : ""), k->section);
            section = k->section;
        }
        const char *field = (const char *)t + k->off;
        char buf[64];
        switch (k->kind) {
        case KEY_BOOL:
            snprintf(buf, sizeof buf, "%s", *(const bool *)field ? "on" : "off");
            break;
        case KEY_DOUBLE:
            fmt_double(buf, sizeof buf, *(const double *)field);
            break;
        case KEY_LONG:
            snprintf(buf, sizeof buf, "%ld", *(const long *)field);
            break;
        }
        fprintf(f, "%s = %s\n", k->name, buf);
    }
    int bad = ferror(f);
    if (fclose(f) != 0 || bad)
        return hb_err_set(e, -EIO, "%s: write failed", path);
    return 0;
}

/* The EMPS stand-in. The drive gain gtau = 35.15 N/V is split into a 4 mm lead and the kt
 * that gives it; the motor encoder is a 1000-line incremental one read x4 (4000 counts a
 * revolution: 1 um of table travel). */
void indsim_truth_emps(struct indsim_truth *t, double fc_asym)
{
    const double fc = 20.3935;
    *t = (struct indsim_truth){
        .lead_m = 0.004,
        .kt_nm_per_v = 35.15 * 0.004 / (2 * M_PI),
        .mass_kg = 95.1089,
        .stroke_m = 0.3,
        .x0_m = 0.02,
        .endstops = true,
        .coulomb = true,
        .stribeck = false,
        .viscous = true,
        .friction_asymmetry = fc_asym != 0,
        .fc_pos_n = fc * (1 + fc_asym),
        .fc_neg_n = -fc * (1 - fc_asym),
        /* Stribeck is off: Fs = Fc keeps the break-away at the Coulomb level should a
         * user switch it on, and vs is a typical value. */
        .fs_pos_n = fc * (1 + fc_asym),
        .fs_neg_n = -fc * (1 - fc_asym),
        .vs_pos_mps = 1e-3,
        .vs_neg_mps = -1e-3,
        .muv_pos_nspm = 203.5034,
        .muv_neg_nspm = 203.5034,
        .compliance = false,
        .c1_per_n = 0,
        .c2_m_per_n = 0,
        .lt_m = 0.3,
        .quantisation = true,
        .motor_counts_per_rev = 4000,
        .scale_res_m = 1e-6,
        .backlash = false,
        .backlash_m = 5e-6,
        .cogging = false,
        .cogging_n = 2,
        .cogging_per_rev = 6,
        .lead_error = false,
        .lead_error_m = 2e-6,
        .lead_error_period_m = 0.004,
        /* The published model subtracts OF, as the project subtracts offset_force_n. */
        .offset_force = true,
        .offset_force_n = -3.1648,
        .feedback_delay = false,
        .scale_delay_s = 0.0025,
    };
}

int indsim_truth_resolve(const struct indsim_opts *o, struct indsim_truth *t, struct hb_err *e)
{
    int rc;
    if (o->truth_path)
        rc = indsim_truth_load(t, o->truth_path, e);
    else if (o->preset == INDSIM_PRESET_EMPS)
        indsim_truth_emps(t, o->emps_fc_asym), rc = 0;
    else
        rc = indsim_truth_load(t, "params/paper.ini", e);
    if (rc < 0)
        return rc;
    for (int i = 0; i < o->nsets; i++)
        if ((rc = indsim_truth_set(t, o->sets[i], e)) < 0)
            return rc;
    if ((rc = indsim_truth_check(t, e)) < 0)
        return hb_err_prefix(e, rc, "truth %s%s",
                              o->truth_path                     ? o->truth_path
                              : o->preset == INDSIM_PRESET_EMPS ? "(emps preset)"
                                                                : "params/paper.ini",
                              o->nsets ? " with --set" : "");
    return 0;
}

/* ---------------------------------------------------------------- the axis */

/* Tolerances on the local error of one step, per component (indsim.h). The encoder
 * resolves 3.8 nm: a picometre per step leaves room for millions of steps. */
#define TOL_X_M 1e-12
#define TOL_V_MPS 1e-10
#define TOL_Z_M 1e-13
#define MAX_STEPS_PER_SAMPLE 1000000

/* One direction of the friction, with the switches applied. */
struct dir {
    double fc, dfs, vs,
        mu;           /* Coulomb level, Stribeck excess Fs - Fc, Stribeck speed, viscous */
    double breakaway; /* g(0) */
};

struct indsim_axis {
    struct indsim_truth t;
    enum indsim_friction law;
    double dt;
    double kf; /* N/V */
    struct dir pos, neg;
    double sigma0, sigma1; /* LuGre */
    double g_floor;
    double eps;     /* tanh */
    double dv, tau; /* switch */
    double cog_k;   /* 2 pi n / lead */
    double res_motor;

    /* Held over the current sample period. */
    double fd;
    double y[3]; /* xm, v, z */
    double xt, nut, f;
    int64_t k;

    /* Feedback delay: x_t(t_j + phi) for the last m + 1 samples j (see advance). */
    int m;
    double phi;
    double *hist;
    double x_scale;

    gsl_odeiv2_system sys;
    double tol[3]; /* per-step absolute tolerances: x, v, z */
    gsl_odeiv2_driver *drv;
    double h;
    uint64_t steps, rejected;
};

static double friction_g(const struct dir *d, double v)
{
    double g = d->fc;
    if (d->dfs != 0)
        g += d->dfs * exp(-fabs(v) / d->vs);
    return g;
}

static double friction_dg(const struct dir *d, double v)
{
    if (d->dfs == 0)
        return 0;
    return -d->dfs / d->vs * exp(-fabs(v) / d->vs) * (v > 0 ? 1 : v < 0 ? -1 : 0);
}

static double cogging_force(const struct indsim_axis *a, double xm)
{
    if (!a->t.cogging)
        return 0;
    return a->t.cogging_n * sin(a->cog_k * xm + a->t.cogging_phase_rad);
}

static double cogging_slope(const struct indsim_axis *a, double xm)
{
    if (!a->t.cogging)
        return 0;
    return a->t.cogging_n * a->cog_k * cos(a->cog_k * xm + a->t.cogging_phase_rad);
}

static double offset_force(const struct indsim_axis *a)
{
    return a->t.offset_force ? a->t.offset_force_n : 0;
}

/* Ff and, for the Jacobian, dFf/dv, dFf/dz and dz/dt's derivatives. fe is everything but
 * friction (the switch law needs it). */
struct fric {
    double f, zdot;
    double df_dv, df_dz, dzdot_dv, dzdot_dz;
};

static void friction(const struct indsim_axis *a, double v, double z, double fe, struct fric *r)
{
    const struct dir *d = v > 0 ? &a->pos : v < 0 ? &a->neg : (fe >= 0 ? &a->pos : &a->neg);
    double mu = d->mu;
    *r = (struct fric){0};
    switch (a->law) {
    case INDSIM_FRICTION_LUGRE: {
        if (a->sigma0 == 0) { /* no Coulomb, no Stribeck: viscous only */
            r->f = mu * v;
            r->df_dv = mu;
            return;
        }
        double g = fmax(friction_g(d, v), a->g_floor);
        double av = fabs(v), sv = v > 0 ? 1 : v < 0 ? -1 : 0;
        r->zdot = v - a->sigma0 * av * z / g;
        r->dzdot_dz = -a->sigma0 * av / g;
        double dg = friction_g(d, v) > a->g_floor ? friction_dg(d, v) : 0;
        r->dzdot_dv = 1 - a->sigma0 * sv * z / g + a->sigma0 * av * z * dg / (g * g);
        r->f = a->sigma0 * z + a->sigma1 * r->zdot + mu * v;
        r->df_dz = a->sigma0 + a->sigma1 * r->dzdot_dz;
        r->df_dv = a->sigma1 * r->dzdot_dv + mu;
        return;
    }
    case INDSIM_FRICTION_TANH: {
        double g = friction_g(d, v), th = tanh(v / a->eps);
        r->f = mu * v + th * g;
        r->df_dv = mu + (1 - th * th) / a->eps * g + th * friction_dg(d, v);
        return;
    }
    case INDSIM_FRICTION_SWITCH: {
        if (fabs(v) < a->dv) {
            double brk = fe >= 0 ? a->pos.breakaway : a->neg.breakaway;
            if (fabs(fe) <= brk) { /* stuck: hold, and bleed off the residual speed */
                r->f = fe + a->t.mass_kg * v / a->tau;
                r->df_dv = a->t.mass_kg / a->tau;
            } else { /* breaking away in the direction of fe */
                r->f = (fe > 0 ? brk : -brk) + mu * v;
                r->df_dv = mu;
            }
            return;
        }
        double sv = v > 0 ? 1 : -1;
        r->f = sv * friction_g(d, v) + mu * v;
        r->df_dv = mu + sv * friction_dg(d, v);
        return;
    }
    }
}

static int rhs(double t, const double y[], double dydt[], void *params)
{
    (void)t;
    const struct indsim_axis *a = params;
    double fe = a->fd - offset_force(a) + cogging_force(a, y[0]);
    struct fric r;
    friction(a, y[1], y[2], fe, &r);
    dydt[0] = y[1];
    dydt[1] = (fe - r.f) / a->t.mass_kg;
    dydt[2] = r.zdot;
    return GSL_SUCCESS;
}

static int jac(double t, const double y[], double *dfdy, double dfdt[], void *params)
{
    (void)t;
    const struct indsim_axis *a = params;
    double fe = a->fd - offset_force(a) + cogging_force(a, y[0]);
    struct fric r;
    friction(a, y[1], y[2], fe, &r);
    double m = a->t.mass_kg;
    double J[3][3] = {
        {0, 1, 0},
        {cogging_slope(a, y[0]) / m, -r.df_dv / m, -r.df_dz / m},
        {0, r.dzdot_dv, r.dzdot_dz},
    };
    memcpy(dfdy, J, sizeof J);
    dfdt[0] = dfdt[1] = dfdt[2] = 0;
    return GSL_SUCCESS;
}

/* The table for motor position xm under screw force f, advancing the play from its last
 * state (eq. 9 with the backlash and the lead error; indsim.h). */
static double table_solve(struct indsim_axis *a, double xm, double f)
{
    const struct indsim_truth *t = &a->t;
    double xt = a->xt, nut = a->nut;
    for (int i = 0; i < 20; i++) {
        double s =
            xm - (t->compliance ? f * (t->c1_per_n * (t->lt_m - xt) + t->c2_m_per_n) : 0);
        nut = s;
        if (t->backlash) {
            double half = 0.5 * t->backlash_m;
            nut = fmin(fmax(a->nut, s - half), s + half);
        }
        double next = nut;
        if (t->lead_error)
            next += t->lead_error_m *
                    sin(2 * M_PI * nut / t->lead_error_period_m + t->lead_error_phase_rad);
        /* Without compliance one pass is exact; with it the contraction is |f C1| ~ 1e-5,
         * so 1e-16 relative is reached in about three. */
        bool done = !t->compliance || fabs(next - xt) <= 1e-16 * fmax(1.0, fabs(next));
        xt = next;
        if (done)
            break;
    }
    a->nut = nut;
    a->xt = xt;
    return xt;
}

static void table_update(struct indsim_axis *a, double xm)
{
    a->f = a->fd + cogging_force(a, xm);
    table_solve(a, xm, a->f);
}

static void dir_init(struct dir *d, const struct indsim_truth *t, double fc, double fs,
                     double vs, double mu)
{
    d->fc = t->coulomb ? fabs(fc) : 0;
    d->dfs = t->stribeck ? fabs(fs) - fabs(fc) : 0;
    d->vs = fabs(vs);
    d->mu = t->viscous ? mu : 0;
    d->breakaway = d->fc + d->dfs;
}

void indsim_axis_tolerances(const struct indsim_axis *a, double *x_m, double *v_mps,
                            double *z_m)
{
    *x_m = a->tol[0];
    *v_mps = a->tol[1];
    *z_m = a->tol[2];
}

int indsim_axis_new(struct indsim_axis **out, const struct indsim_truth *t,
                    const struct indsim_opts *o, struct hb_err *e)
{
    int rc = indsim_truth_check(t, e);
    if (rc < 0)
        return rc;
    if (!(o->rate_hz >= 500 && o->rate_hz <= 100000))
        return hb_err_set(e, -EINVAL, "rate %g Hz: must lie in 500 .. 100000", o->rate_hz);
    struct indsim_axis *a = calloc(1, sizeof *a);
    if (!a)
        return hb_err_set(e, -ENOMEM, "out of memory");
    a->t = *t;
    a->law = o->friction;
    a->dt = 1.0 / o->rate_hz;
    a->kf = t->kt_nm_per_v * 2 * M_PI / t->lead_m;
    dir_init(&a->pos, t, t->fc_pos_n, t->fs_pos_n, t->vs_pos_mps, t->muv_pos_nspm);
    if (t->friction_asymmetry)
        dir_init(&a->neg, t, t->fc_neg_n, t->fs_neg_n, t->vs_neg_mps, t->muv_neg_nspm);
    else
        a->neg = a->pos;
    double brk = fmax(a->pos.breakaway, a->neg.breakaway);
    switch (o->friction) {
    case INDSIM_FRICTION_LUGRE:
        if (!(o->lugre_z_break_m > 0)) {
            rc = hb_err_set(e, -EINVAL, "lugre z_break %g m: must be > 0", o->lugre_z_break_m);
            goto fail;
        }
        a->sigma0 = brk / o->lugre_z_break_m;
        if (!(o->lugre_zeta >= 0)) {
            rc = hb_err_set(e, -EINVAL, "lugre damping ratio %g: must be >= 0", o->lugre_zeta);
            goto fail;
        }
        a->sigma1 = 2 * o->lugre_zeta * sqrt(a->sigma0 * t->mass_kg);
        a->g_floor = 0.02 * brk;
        break;
    case INDSIM_FRICTION_TANH:
        if (!(o->tanh_eps_mps > 0)) {
            rc = hb_err_set(e, -EINVAL, "tanh eps %g m/s: must be > 0", o->tanh_eps_mps);
            goto fail;
        }
        a->eps = o->tanh_eps_mps;
        break;
    case INDSIM_FRICTION_SWITCH:
        if (!(o->switch_dv_mps > 0) || !(o->switch_tau_s > 0)) {
            rc = hb_err_set(e, -EINVAL, "switch band %g m/s and tau %g s: must be > 0",
                             o->switch_dv_mps, o->switch_tau_s);
            goto fail;
        }
        a->dv = o->switch_dv_mps;
        a->tau = o->switch_tau_s;
        break;
    }
    a->cog_k = 2 * M_PI * t->cogging_per_rev / t->lead_m;
    a->res_motor = t->lead_m / (double)t->motor_counts_per_rev;

    a->y[0] = t->x0_m;
    a->xt = a->nut = a->x_scale = t->x0_m;
    table_update(a, t->x0_m);

    /* d = m dt - phi: the scale's reading at t_k is x_t(t_{k-m} + phi). */
    double d = t->feedback_delay ? t->scale_delay_s : 0;
    a->m = (int)ceil(d / a->dt - 1e-9);
    a->phi = a->m * a->dt - d;
    if (a->phi < 1e-9 * a->dt)
        a->phi = 0;
    a->hist = malloc((size_t)(a->m + 1) * sizeof *a->hist);
    if (!a->hist) {
        rc = hb_err_set(e, -ENOMEM, "out of memory");
        goto fail;
    }
    for (int i = 0; i <= a->m; i++)
        a->hist[i] = t->x0_m;

    const gsl_odeiv2_step_type *type = o->stepper == INDSIM_STEP_RK8PD  ? gsl_odeiv2_step_rk8pd
                                       : o->stepper == INDSIM_STEP_RKCK ? gsl_odeiv2_step_rkck
                                                                        : gsl_odeiv2_step_rkf45;
    /* Integration failures come back as return codes, not as GSL's default abort. */
    gsl_set_error_handler_off();
    a->sys = (gsl_odeiv2_system){rhs, jac, 3, a};
    if (!(o->tol_scale > 0 && o->tol_scale <= 1e3)) {
        rc = hb_err_set(e, -EINVAL, "tolerance scale %g: must lie in (0, 1000]", o->tol_scale);
        goto fail;
    }
    a->tol[0] = TOL_X_M * o->tol_scale;
    a->tol[1] = TOL_V_MPS * o->tol_scale;
    a->tol[2] = TOL_Z_M * o->tol_scale;
    a->h = a->dt;
    a->drv =
        gsl_odeiv2_driver_alloc_scaled_new(&a->sys, type, a->h, 1.0, 0.0, 1.0, 0.0, a->tol);
    if (!a->drv) {
        rc = hb_err_set(e, -ENOMEM, "cannot allocate the GSL driver");
        goto fail;
    }
    *out = a;
    return 0;
fail:
    free(a->hist);
    free(a);
    return rc;
}

void indsim_axis_free(struct indsim_axis *a)
{
    if (!a)
        return;
    if (a->drv)
        gsl_odeiv2_driver_free(a->drv);
    free(a->hist);
    free(a);
}

/* Integrates from local time *t to t1 inside the current sample period, advancing the
 * play after every accepted step. */
static int integrate_to(struct indsim_axis *a, double *t, double t1, struct hb_err *e)
{
    gsl_odeiv2_driver *d = a->drv;
    unsigned long n0 = d->e->count, f0 = d->e->failed_steps;
    while (*t < t1) {
        if (d->e->count - n0 > MAX_STEPS_PER_SAMPLE)
            return hb_err_set(e, -ETIMEDOUT,
                               "t = %.6f s: the integrator needed over %d steps in one sample",
                               (double)a->k * a->dt, MAX_STEPS_PER_SAMPLE);
        double x0 = a->y[0], v0 = a->y[1], tb = *t;
        double h = a->h;
        int rc = gsl_odeiv2_evolve_apply(d->e, d->c, d->s, &a->sys, t, t1, &h, a->y);
        if (rc != GSL_SUCCESS)
            return hb_err_set(e, -EIO, "t = %.6f s: GSL odeiv2 failed: %s",
                               (double)a->k * a->dt + tb, gsl_strerror(rc));
        /* A step cut short to land on t1 says nothing about the natural step size. */
        if (*t < t1 || h > a->h)
            a->h = h;
        if (a->t.backlash && v0 * a->y[1] < 0) {
            /* The turning point, for linear velocity over the step. */
            double tau = (*t - tb) * v0 / (v0 - a->y[1]);
            table_update(a, x0 + 0.5 * v0 * tau);
        }
        table_update(a, a->y[0]);
    }
    a->steps += d->e->count - n0;
    a->rejected += d->e->failed_steps - f0;
    return 0;
}

int indsim_axis_advance(struct indsim_axis *a, double u_v, struct hb_err *e)
{
    double u = fmin(fmax(u_v, -U_MAX_V), U_MAX_V);
    a->fd = a->kf * u;
    /* The force jumps at the boundary: the screw winds up to it at once. */
    table_update(a, a->y[0]);
    gsl_odeiv2_driver_reset(a->drv);
    a->h = fmin(a->h, a->dt);
    double t = 0;
    int rc;
    int slot = (int)(a->k % (a->m + 1));
    if (a->phi > 0) {
        if ((rc = integrate_to(a, &t, a->phi, e)) < 0)
            return rc;
        a->hist[slot] = a->xt; /* x_t(t_k + phi) */
    }
    if ((rc = integrate_to(a, &t, a->dt, e)) < 0)
        return rc;
    a->k++;
    if (a->phi == 0)
        a->hist[a->k % (a->m + 1)] = a->xt; /* x_t(t_k^-) */
    /* Reading at t_k: x_t(t_{k-m} + phi); before t = 0 the start position. */
    a->x_scale = a->k - a->m < 0 ? a->t.x0_m : a->hist[(a->k - a->m) % (a->m + 1)];
    double margin = 1e-3;
    if (a->y[0] < -margin || a->y[0] > a->t.stroke_m + margin || !isfinite(a->y[0]))
        return hb_err_set(e, -ERANGE,
                           "t = %.4f s: the motor reached %.6g m, outside the stroke 0 .. %g m "
                           "(the loop is unstable at these gains or the command too large)",
                           (double)a->k * a->dt, a->y[0], a->t.stroke_m);
    return 0;
}

void indsim_axis_state(const struct indsim_axis *a, struct indsim_state *st)
{
    *st = (struct indsim_state){
        .k = a->k,
        .t_s = (double)a->k * a->dt,
        .x_motor_m = a->y[0],
        .v_mps = a->y[1],
        .z_m = a->y[2],
        .x_table_m = a->xt,
        .x_scale_m = a->x_scale,
        .nut_m = a->nut,
        .force_n = a->f,
        .steps = a->steps,
        .rejected = a->rejected,
    };
}

static double quantise(double x, double res, bool on)
{
    return on ? floor(x / res) * res : x;
}

void indsim_axis_read(const struct indsim_axis *a, const struct indsim_opts *o, double *motor_m,
                      double *scale_m)
{
    uint64_t seed = o->seed ^ SEED_SALT;
    double nm = o->motor_noise_m * rng_gauss(seed, a->k, RNG_STREAM_NOISE_MOTOR);
    double ns = o->scale_noise_m * rng_gauss(seed, a->k, RNG_STREAM_NOISE_SCALE);
    *motor_m = quantise(a->y[0] + nm, a->res_motor, a->t.quantisation);
    *scale_m = quantise(a->x_scale + ns, a->t.scale_res_m, a->t.quantisation);
}

/* ---------------------------------------------------------------- the reference */

enum seg_kind { SEG_HOLD, SEG_MOVE, SEG_SINE, SEG_COS };

/* One piece of the reference from t0 for dur seconds. A move is a bang-bang acceleration
 * (trapezoidal velocity) from p0 to p1; SEG_COS is c - amp cos(2 pi tau / period), which
 * starts and ends at rest at c - amp; SEG_SINE is c + amp sin(2 pi tau / period) (starts
 * at full speed), open-ended. */
struct seg {
    enum seg_kind kind;
    double t0, dur;
    double p0, p1, acc, ta, tc, vpk; /* move */
    double c, amp, period;           /* sine, cos */
};

struct indsim_profile_plan {
    struct seg *v;
    size_t n, cap, cursor;
    double t_end, pos; /* where the plan ends so far */
    double lo, hi;     /* the positions it reaches */
    double until;      /* build this far */
};

static int plan_push(struct indsim_profile_plan *p, struct seg s)
{
    if (p->n == p->cap) {
        size_t cap = p->cap ? 2 * p->cap : 64;
        struct seg *v = realloc(p->v, cap * sizeof *v);
        if (!v)
            return -ENOMEM;
        p->v = v;
        p->cap = cap;
    }
    s.t0 = p->t_end;
    p->v[p->n++] = s;
    p->t_end += s.dur;
    return 0;
}

static void plan_reach(struct indsim_profile_plan *p, double x)
{
    p->lo = fmin(p->lo, x);
    p->hi = fmax(p->hi, x);
}

static int plan_hold(struct indsim_profile_plan *p, double dur)
{
    if (dur <= 0)
        return 0;
    return plan_push(p, (struct seg){.kind = SEG_HOLD, .dur = dur, .p0 = p->pos});
}

static int plan_move(struct indsim_profile_plan *p, double target, double v, double acc)
{
    double d = fabs(target - p->pos);
    if (d == 0)
        return 0;
    struct seg s = {.kind = SEG_MOVE, .p0 = p->pos, .p1 = target, .acc = acc};
    if (d >= v * v / acc) { /* reaches v: accelerate, cruise, brake */
        s.ta = v / acc;
        s.tc = (d - v * v / acc) / v;
        s.vpk = v;
    } else { /* triangular */
        s.ta = sqrt(d / acc);
        s.tc = 0;
        s.vpk = acc * s.ta;
    }
    s.dur = 2 * s.ta + s.tc;
    plan_reach(p, target);
    p->pos = target;
    return plan_push(p, s);
}

static int plan_cos(struct indsim_profile_plan *p, double c, double amp, double period, int n,
                    double v, double acc)
{
    int rc = plan_move(p, c - amp, v, acc);
    if (rc < 0)
        return rc;
    plan_reach(p, c - amp);
    plan_reach(p, c + amp);
    return plan_push(
        p,
        (struct seg){.kind = SEG_COS, .dur = n * period, .c = c, .amp = amp, .period = period});
}

static void seg_at(const struct seg *s, double t, double *x, double *v, double *a)
{
    double tau = t - s->t0;
    switch (s->kind) {
    case SEG_HOLD:
        *x = s->p0, *v = 0, *a = 0;
        return;
    case SEG_SINE:
    case SEG_COS: {
        double w = 2 * M_PI / s->period;
        if (s->kind == SEG_SINE) {
            *x = s->c + s->amp * sin(w * tau);
            *v = s->amp * w * cos(w * tau);
            *a = -s->amp * w * w * sin(w * tau);
        } else {
            *x = s->c - s->amp * cos(w * tau);
            *v = s->amp * w * sin(w * tau);
            *a = s->amp * w * w * cos(w * tau);
        }
        return;
    }
    case SEG_MOVE: {
        double sg = s->p1 > s->p0 ? 1 : -1, acc = s->acc, d;
        tau = fmin(fmax(tau, 0), s->dur);
        if (tau < s->ta) {
            d = 0.5 * acc * tau * tau, *v = acc * tau, *a = acc;
        } else if (tau < s->ta + s->tc) {
            d = 0.5 * acc * s->ta * s->ta + s->vpk * (tau - s->ta), *v = s->vpk, *a = 0;
        } else {
            double r = s->dur - tau; /* time left */
            d = fabs(s->p1 - s->p0) - 0.5 * acc * r * r, *v = acc * r, *a = -acc;
        }
        *x = s->p0 + sg * d, *v *= sg, *a *= sg;
        return;
    }
    }
}

void indsim_profile_at(struct indsim_profile_plan *p, double t_s, double *x_m, double *v_mps,
                       double *a_mps2)
{
    if (p->n == 0 || t_s >= p->t_end) { /* past the plan (a sine never ends): at rest */
        *x_m = p->pos, *v_mps = 0, *a_mps2 = 0;
        return;
    }
    /* Time runs forwards in a run: walk from the last segment used. */
    size_t i = p->cursor < p->n ? p->cursor : 0;
    if (t_s < p->v[i].t0)
        i = 0;
    while (i + 1 < p->n && t_s >= p->v[i + 1].t0)
        i++;
    p->cursor = i;
    seg_at(&p->v[i], t_s, x_m, v_mps, a_mps2);
}

void indsim_profile_free(struct indsim_profile_plan *p)
{
    if (!p)
        return;
    free(p->v);
    free(p);
}

#define TRY(expr)                                                                              \
    do {                                                                                       \
        if ((rc = (expr)) < 0)                                                                 \
            goto out;                                                                          \
    } while (0)

static int plan_build(struct indsim_profile_plan *p, const struct indsim_opts *o, double c,
                      struct hb_err *e)
{
    int rc = 0;
    double acc = o->accel_mps2, dwell = o->dwell_s;
    TRY(plan_hold(p, o->start_s));
    switch (o->profile) {
    case INDSIM_PROFILE_SINE:
        plan_reach(p, c - o->amplitude_m);
        plan_reach(p, c + o->amplitude_m);
        TRY(plan_push(p, (struct seg){.kind = SEG_SINE,
                                      .dur = INFINITY,
                                      .c = c,
                                      .amp = o->amplitude_m,
                                      .period = o->period_s}));
        break;
    case INDSIM_PROFILE_TRAPEZOID: {
        double h = 0.5 * o->distance_m;
        TRY(plan_move(p, c - h, o->speeds_mps[0], acc));
        TRY(plan_hold(p, dwell));
        for (int i = 0; p->t_end < p->until; i = (i + 1) % o->nspeeds) {
            double v = o->speeds_mps[i];
            TRY(plan_move(p, c + h, v, acc));
            TRY(plan_hold(p, dwell));
            TRY(plan_move(p, c - h, v, acc));
            TRY(plan_hold(p, dwell));
        }
        break;
    }
    case INDSIM_PROFILE_MULTI:
        /* Every speed from 0.5 to 40 mm/s, both directions, long and short dwells,
         * smooth (cosine) and bang-bang (trapezoid) reversals. */
        while (p->t_end < p->until) {
            TRY(plan_cos(p, c, 0.005, 1.0, 2, 0.02, acc)); /* 31 mm/s */
            TRY(plan_hold(p, dwell));
            TRY(plan_cos(p, c, 0.001, 4.0, 1, 0.005, acc)); /* 1.6 mm/s */
            TRY(plan_hold(p, dwell));
            TRY(plan_cos(p, c, 0.010, 1.6, 2, 0.02, acc)); /* 39 mm/s */
            TRY(plan_hold(p, dwell));
            /* {target relative to c, speed}: getting there at 10 mm/s, then slow moves. */
            static const double moves[][2] = {
                {-0.0005, 0.010}, {0.0005, 0.0005}, {-0.0005, 0.0005}, /* 0.5 mm/s */
                {0.010, 0.040},   {-0.010, 0.040},                     /* 40 mm/s */
                {0.002, 0.010},   {-0.002, 0.002},  {0.002, 0.002},    /* 2 mm/s */
                {0.004, 0.010},   {-0.004, 0.010},  {0, 0.010},        /* 10 mm/s */
            };
            for (size_t i = 0; i < sizeof moves / sizeof moves[0]; i++) {
                TRY(plan_move(p, c + moves[i][0], moves[i][1], acc));
                TRY(plan_hold(p, i % 2 ? dwell : 0.5 * dwell));
            }
        }
        break;
    case INDSIM_PROFILE_EMPS: {
        /* Point-to-point moves over 0 .. 0.2 m of the start, as the EMPS record's are. */
        static const double targets[] = {0.20, 0.0, 0.15, 0.05, 0.20, 0.10, 0.0, 0.12};
        for (int i = 0; p->t_end < p->until; i++) {
            size_t n = sizeof targets / sizeof targets[0];
            TRY(plan_move(p, c + targets[i % n], o->speeds_mps[i % o->nspeeds], acc));
            TRY(plan_hold(p, dwell));
        }
        break;
    }
    }
out:
    if (rc < 0)
        return hb_err_set(e, rc, "out of memory building the profile");
    return 0;
}

int indsim_profile_new(struct indsim_profile_plan **out, const struct indsim_opts *o,
                       const struct indsim_truth *t, struct hb_err *e)
{
    static const char *const names[] = {"sine", "trapezoid", "multi", "emps"};
    const char *name = names[o->profile];
    if (o->profile == INDSIM_PROFILE_SINE && !(o->period_s > 0 && o->amplitude_m >= 0))
        return hb_err_set(e, -EINVAL,
                           "profile sine: period %g s must be > 0, amplitude %g m "
                           ">= 0",
                           o->period_s, o->amplitude_m);
    if (!(o->start_s >= 0 && o->dwell_s >= 0 && o->accel_mps2 > 0))
        return hb_err_set(e, -EINVAL,
                           "profile %s: start %g s and dwell %g s must be >= 0, "
                           "acceleration %g m/s^2 > 0",
                           name, o->start_s, o->dwell_s, o->accel_mps2);
    if (o->profile == INDSIM_PROFILE_TRAPEZOID || o->profile == INDSIM_PROFILE_EMPS) {
        if (o->nspeeds < 1)
            return hb_err_set(e, -EINVAL, "profile %s needs at least one speed", name);
        for (int i = 0; i < o->nspeeds; i++)
            if (!(o->speeds_mps[i] > 0))
                return hb_err_set(e, -EINVAL, "profile %s: speed %g m/s must be > 0", name,
                                   o->speeds_mps[i]);
    }
    if (o->profile == INDSIM_PROFILE_TRAPEZOID && !(o->distance_m > 0))
        return hb_err_set(e, -EINVAL, "profile trapezoid: distance %g m must be > 0",
                           o->distance_m);
    struct indsim_profile_plan *p = calloc(1, sizeof *p);
    if (!p)
        return hb_err_set(e, -ENOMEM, "out of memory");
    p->pos = p->lo = p->hi = t->x0_m;
    p->until = o->duration_s;
    int rc = plan_build(p, o, t->x0_m, e);
    if (rc == 0 && (p->lo < 0 || p->hi > t->stroke_m))
        rc = hb_err_set(e, -EINVAL,
                         "profile %s reaches %.6g .. %.6g m, outside the stroke 0 .. %g m "
                         "(x0_m = %g; make the motion smaller or move x0_m)",
                         name, p->lo, p->hi, t->stroke_m, t->x0_m);
    if (rc < 0) {
        indsim_profile_free(p);
        return rc;
    }
    *out = p;
    return 0;
}

/* ---------------------------------------------------------------- a reference file */

#define REF_NCOLS 4

void indsim_ref_free(struct indsim_ref *r)
{
    if (!r)
        return;
    free(r->x_m);
    free(r->v_mps);
    free(r->a_mps2);
    free(r);
}

static int ref_grow(struct indsim_ref *r, int64_t *cap)
{
    if (r->n < *cap)
        return 0;
    int64_t c = *cap ? 2 * *cap : 4096;
    double *x = realloc(r->x_m, (size_t)c * sizeof *x);
    if (x)
        r->x_m = x;
    double *v = realloc(r->v_mps, (size_t)c * sizeof *v);
    if (v)
        r->v_mps = v;
    double *a = realloc(r->a_mps2, (size_t)c * sizeof *a);
    if (a)
        r->a_mps2 = a;
    if (!x || !v || !a)
        return -ENOMEM;
    *cap = c;
    return 0;
}

/* Splits line in place at the commas into at most max fields, each trimmed of blanks
 * and a trailing CR. Returns the number of fields (max + 1 when there are more). */
static int split_fields(char *line, char **field, int max)
{
    int n = 0;
    for (char *p = line;; p++) {
        while (*p == ' ' || *p == '\t')
            p++;
        char *end = strchr(p, ',');
        char *stop = end ? end : p + strlen(p);
        char *q = stop;
        while (q > p && (q[-1] == ' ' || q[-1] == '\t' || q[-1] == '\r' || q[-1] == '\n'))
            q--;
        *q = 0;
        if (n < max)
            field[n] = p;
        n++;
        if (!end)
            break;
        p = end;
    }
    return n > max ? max + 1 : n;
}

int indsim_ref_load(struct indsim_ref **out, const char *path, double rate_hz,
                    struct hb_err *e)
{
    static const char *const names[REF_NCOLS] = {"t_s", "x_ref_m", "v_ref_mps", "a_ref_mps2"};
    enum { MAX_FIELDS = 64 };
    struct indsim_ref *r = NULL;
    char *line = NULL, *field[MAX_FIELDS];
    size_t len = 0;
    int col[REF_NCOLS] = {-1, -1, -1, -1}, nfields = 0, rc = 0;
    long lineno = 0, empty_at = 0;
    int64_t cap = 0, max_rows = llround(3600 * rate_hz);
    double dt = 1 / rate_hz;

    if (!(rate_hz >= 500 && rate_hz <= 100000))
        return hb_err_set(e, -EINVAL, "rate %g Hz: must lie in 500 .. 100000", rate_hz);
    FILE *f = fopen(path, "r");
    if (!f)
        return hb_err_set(e, -errno, "%s: cannot open: %s", path, strerror(errno));
    r = calloc(1, sizeof *r);
    if (!r) {
        rc = hb_err_set(e, -ENOMEM, "out of memory");
        goto out;
    }
    while (getline(&line, &len, f) >= 0) {
        lineno++;
        int n = split_fields(line, field, MAX_FIELDS);
        if (n == 1 && !*field[0]) { /* empty: only at the end */
            if (!empty_at)
                empty_at = lineno;
            continue;
        }
        if (empty_at) {
            rc = hb_err_set(e, -EINVAL, "%s:%ld: empty line inside the reference", path,
                             empty_at);
            goto out;
        }
        if (lineno == 1) {
            if (n > MAX_FIELDS) {
                rc = hb_err_set(e, -EINVAL, "%s:1: more than %d columns", path, MAX_FIELDS);
                goto out;
            }
            for (int i = 0; i < n; i++)
                for (int c = 0; c < REF_NCOLS; c++)
                    if (strcmp(field[i], names[c]) == 0) {
                        if (col[c] >= 0) {
                            rc = hb_err_set(e, -EINVAL, "%s:1: column '%s' twice", path,
                                             names[c]);
                            goto out;
                        }
                        col[c] = i;
                    }
            for (int c = 0; c < REF_NCOLS; c++)
                if (col[c] < 0) {
                    rc = hb_err_set(e, -EINVAL,
                                     "%s:1: no column '%s' (the header needs "
                                     "t_s,x_ref_m,v_ref_mps,a_ref_mps2)",
                                     path, names[c]);
                    goto out;
                }
            nfields = n;
            continue;
        }
        if (n != nfields) {
            rc = hb_err_set(e, -EINVAL, "%s:%ld: %s%d fields, the header has %d", path, lineno,
                             n > MAX_FIELDS ? "over " : "", n > MAX_FIELDS ? MAX_FIELDS : n,
                             nfields);
            goto out;
        }
        if (r->n == max_rows) {
            rc = hb_err_set(e, -EINVAL, "%s:%ld: over 3600 s of reference at %g Hz", path,
                             lineno, rate_hz);
            goto out;
        }
        double v[REF_NCOLS];
        for (int c = 0; c < REF_NCOLS; c++)
            if (parse_double(field[col[c]], &v[c]) < 0) {
                rc = hb_err_set(e, -EINVAL, "%s:%ld: %s = '%s': not a finite number", path,
                                 lineno, names[c], field[col[c]]);
                goto out;
            }
        /* Uniform from 0 at the sample rate: the record's row k is the reference's. */
        double want = (double)r->n * dt;
        if (fabs(v[0] - want) > 1e-3 * dt) {
            rc = hb_err_set(e, -EINVAL,
                             "%s:%ld: t_s = %.17g, expected %.17g (row %lld at %g Hz from "
                             "t_s = 0; write t_s with %%.17g)",
                             path, lineno, v[0], want, (long long)r->n, rate_hz);
            goto out;
        }
        if (ref_grow(r, &cap) < 0) {
            rc = hb_err_set(e, -ENOMEM, "out of memory");
            goto out;
        }
        r->x_m[r->n] = v[1];
        r->v_mps[r->n] = v[2];
        r->a_mps2[r->n] = v[3];
        r->n++;
    }
    if (ferror(f)) {
        rc = hb_err_set(e, -EIO, "%s: read failed", path);
        goto out;
    }
    if (lineno == 0 || nfields == 0) {
        rc = hb_err_set(e, -EINVAL,
                         "%s: empty (expected the header t_s,x_ref_m,v_ref_mps,"
                         "a_ref_mps2)",
                         path);
        goto out;
    }
    if (r->n == 0)
        rc = hb_err_set(e, -EINVAL, "%s: a header and no rows", path);
out:
    free(line);
    fclose(f);
    if (rc < 0) {
        indsim_ref_free(r);
        return rc;
    }
    *out = r;
    return 0;
}

/* ---------------------------------------------------------------- the controller */

struct ctrl {
    enum indsim_controller kind;
    double T;
    double kp, ki, kd, kff_v, kff_a; /* pid */
    double kpp, kvp, kvi;            /* ppi */
    double pd_kp, pd_kv;             /* pd */
    struct indsim_ctrld cd;          /* ctrld */
    double alpha;                    /* pole of the velocity estimate's filter */
    double integ, q_prev, dq;
    bool started;
};

static void ctrl_init(struct ctrl *c, const struct indsim_opts *o, const struct indsim_truth *t,
                      double ctrl_hz)
{
    double kf = t->kt_nm_per_v * 2 * M_PI / t->lead_m;
    double b = kf / t->mass_kg; /* m/s^2 per volt: the plant is b / s^2 */
    double w = 2 * M_PI * fmin(o->bw_hz, ctrl_hz / 25);
    *c = (struct ctrl){.kind = o->controller, .T = 1.0 / ctrl_hz};
    double tau = 0;
    switch (o->controller) {
    case INDSIM_CTRL_PID:
        /* (s + w)^3 = s^3 + b Kd s^2 + b Kp s + b Ki. */
        c->kp = 3 * w * w / b;
        c->ki = w * w * w / b;
        c->kd = 3 * w / b;
        if (o->feedforward) {
            /* The D term acts on the measurement, so the reference's speed goes in here;
             * the drive is assumed to know its inertia and viscous friction, not its
             * Coulomb friction. */
            double mu = t->viscous ? t->muv_pos_nspm : 0;
            c->kff_v = c->kd + mu / kf;
            c->kff_a = t->mass_kg / kf;
        }
        tau = 1 / (10 * w);
        break;
    case INDSIM_CTRL_PPI: {
        double wv = fmin(3 * w, 2 * M_PI * ctrl_hz / 15);
        c->kvp = wv / b;
        c->kvi = c->kvp * wv / 5;
        c->kpp = wv / 4;
        tau = 1 / (4 * wv);
        break;
    }
    case INDSIM_CTRL_PD:
        /* M s^2 + kf kv s + kf kv kp: natural frequency w, damping 0.7 unless given. */
        c->pd_kv = o->pd_kv > 0 ? o->pd_kv : 2 * 0.7 * w / b;
        c->pd_kp = o->pd_kp > 0 ? o->pd_kp : w / (2 * 0.7);
        tau = 1 / (5 * sqrt(b * c->pd_kv * c->pd_kp));
        break;
    case INDSIM_CTRL_CTRLD:
        c->cd = o->ctrld;
        tau = o->ctrld.vel_filter_s;
        break;
    }
    c->alpha = tau > 0 ? exp(-c->T / tau) : 0;
}

static double clip(double u)
{
    return fmin(fmax(u, -U_MAX_V), U_MAX_V);
}

/* u_k from the motor reading q and the scale reading sc at t_k and the reference
 * (x, v, a) at t_k. */
static double ctrl_step(struct ctrl *c, double q, double sc, double xr, double vr, double ar)
{
    if (!c->started) {
        c->q_prev = q;
        c->started = true;
    }
    /* First-order filtered difference over the controller's period: the velocity
     * estimate of all four (ctrld's filter is off by default: alpha 0). */
    c->dq = c->alpha * c->dq + (1 - c->alpha) * (q - c->q_prev) / c->T;
    c->q_prev = q;
    double e = xr - q, u, raw, ie;
    switch (c->kind) {
    case INDSIM_CTRL_CTRLD: {
        /* ctrld/ctrl.h: position loop on x_fb, velocity loop on the motor. */
        double x_fb = c->cd.loop == INDSIM_LOOP_FULL ? sc : q;
        double ev = c->cd.kp * (xr - x_fb) + c->cd.kvff * vr - c->dq;
        raw = c->cd.kv * ev + c->cd.kv * c->cd.ki * c->integ + c->cd.kaff * ar;
        ie = ev * c->T; /* the integral is in metres, its gain kv ki */
        break;
    }
    case INDSIM_CTRL_PID:
        raw = c->kp * e + c->integ - c->kd * c->dq + c->kff_v * vr + c->kff_a * ar;
        ie = c->ki * c->T * e;
        break;
    case INDSIM_CTRL_PPI: {
        double ev = c->kpp * e - c->dq;
        raw = c->kvp * ev + c->integ;
        ie = c->kvi * c->T * ev;
        break;
    }
    case INDSIM_CTRL_PD:
    default:
        raw = c->pd_kv * (c->pd_kp * e - c->dq);
        ie = 0;
        break;
    }
    u = clip(raw);
    /* Conditional integration: no wind-up while the drive saturates the same way (every
     * integral gain is positive, so the step's sign is its push on the output). */
    if (u == raw || (ie > 0) != (raw > 0))
        c->integ += ie;
    return u;
}

/* ---------------------------------------------------------------- the run */

struct indsim_opts indsim_defaults(void)
{
    return (struct indsim_opts){
        .preset = INDSIM_PRESET_PAPER,
        .rate_hz = 10000,
        .duration_s = 30,
        .seed = 1,
        .friction = INDSIM_FRICTION_LUGRE,
        .lugre_z_break_m = 1e-7,
        .lugre_zeta = 1,
        .tanh_eps_mps = 1e-6,
        .switch_dv_mps = 1e-5,
        .switch_tau_s = 1e-4,
        .stepper = INDSIM_STEP_RKF45,
        .tol_scale = 1,
        .controller = INDSIM_CTRL_PID,
        .bw_hz = 20,
        .feedforward = true,
        .ctrld = {.kp = 70.63,
                  .kv = 200,
                  .ki = 51.53,
                  .kvff = 0.7995,
                  .kaff = 0,
                  .vel_filter_s = 0,
                  .servo_frames = 2,
                  .loop = INDSIM_LOOP_SEMI},
        .profile = INDSIM_PROFILE_SINE,
        .amplitude_m = 0.005,
        .period_s = 1.0,
        .start_s = 0.1,
        .distance_m = 0.010,
        .speeds_mps = {0.002, 0.005, 0.010, 0.020, 0.040},
        .nspeeds = 5,
        .accel_mps2 = 0.5,
        .dwell_s = 0.2,
        .sensors = INDSIM_SENSORS_BOTH,
        .motor_noise_m = 2e-9,
        .scale_noise_m = 20e-9,
        .adc_noise_v = 0.002,
        .adc_bits = 16,
        .jitter_ns = 0,
        .jitter = INDSIM_JITTER_GAUSS,
    };
}

int indsim_preset(struct indsim_opts *o, const char *name, struct hb_err *e)
{
    if (strcmp(name, "paper") == 0) {
        *o = indsim_defaults();
        return 0;
    }
    if (strcmp(name, "emps") != 0)
        return hb_err_set(e, -EINVAL, "preset '%s': expected paper or emps", name);
    *o = indsim_defaults();
    o->preset = INDSIM_PRESET_EMPS;
    o->rate_hz = 1000;
    o->duration_s = 25;
    o->sensors = INDSIM_ONE_NONE;
    o->controller = INDSIM_CTRL_PD;
    /* A lightly damped PD (natural frequency 120 rad/s, damping 0.37 with gtau = 35.15 N/V
     * and 95 kg), of the kind the benchmark describes; our choice, not its numbers. */
    o->pd_kp = 160;
    o->pd_kv = 243;
    o->profile = INDSIM_PROFILE_EMPS;
    o->speeds_mps[0] = 0.10, o->speeds_mps[1] = 0.20, o->speeds_mps[2] = 0.25;
    o->speeds_mps[3] = 0.15;
    o->nspeeds = 4;
    o->accel_mps2 = 2.0;
    o->dwell_s = 0.5;
    o->start_s = 0.5;
    o->motor_noise_m = 0.2e-6;
    o->jitter_ns = 30;
    return 0;
}

static double adc(const struct indsim_opts *o, double u, uint64_t seed, int64_t k)
{
    u += o->adc_noise_v * rng_gauss(seed, k, RNG_STREAM_ADC);
    if (o->adc_bits <= 0)
        return u;
    double q = 2 * U_MAX_V / ldexp(1.0, o->adc_bits);
    double code = nearbyint(u / q), top = ldexp(1.0, o->adc_bits - 1);
    return fmin(fmax(code, -top), top - 1) * q;
}

int64_t indsim_run(const struct indsim_opts *o, const char *csv_path, struct hb_err *e)
{
    return indsim_run_stats(o, csv_path, NULL, e);
}

/* Checks what the run asks of its controller beyond the model's own checks, and gives the
 * controller's rate and the samples each of its outputs is held: 0, or negative with e
 * set. */
static int check_run(const struct indsim_opts *o, double *ctrl_hz, int64_t *ctrl_every,
                     struct hb_err *e)
{
    if (!o->ref_path && !(o->duration_s > 0 && o->duration_s <= 3600))
        return hb_err_set(e, -EINVAL, "duration %g s: must lie in (0, 3600]", o->duration_s);
    if (!(o->jitter_ns >= 0) || !(o->motor_noise_m >= 0) || !(o->scale_noise_m >= 0) ||
        !(o->adc_noise_v >= 0) || o->adc_bits < 0 || o->adc_bits > 24)
        return hb_err_set(e, -EINVAL, "noise levels must be >= 0 and adc bits in 0 .. 24");
    if (o->controller == INDSIM_CTRL_PD && (o->pd_kp < 0 || o->pd_kv < 0))
        return hb_err_set(e, -EINVAL, "pd gains kp %g, kv %g must be >= 0", o->pd_kp,
                           o->pd_kv);
    if (!(o->bw_hz > 0))
        return hb_err_set(e, -EINVAL, "controller bandwidth %g Hz must be > 0", o->bw_hz);
    *ctrl_hz = o->ctrl_hz > 0 ? o->ctrl_hz : o->rate_hz;
    double every = o->rate_hz / *ctrl_hz;
    if (!(o->ctrl_hz >= 0) || !(every >= 1 && fabs(every - round(every)) <= 1e-9 * every))
        return hb_err_set(e, -EINVAL,
                           "controller rate %g Hz: the sample rate %g Hz must be a whole "
                           "multiple of it",
                           o->ctrl_hz, o->rate_hz);
    *ctrl_every = llround(every);
    if (o->controller != INDSIM_CTRL_CTRLD)
        return 0;
    const struct indsim_ctrld *g = &o->ctrld;
    if (!(g->kp >= 0 && g->kv >= 0 && g->ki >= 0 && isfinite(g->kvff) && isfinite(g->kaff) &&
          g->vel_filter_s >= 0 && isfinite(g->kp + g->kv + g->ki + g->vel_filter_s)))
        return hb_err_set(e, -EINVAL,
                           "ctrld gains kp %g, kv %g, ki %g, vel_filter_s %g must be "
                           ">= 0 and finite, kvff %g and kaff %g finite",
                           g->kp, g->kv, g->ki, g->vel_filter_s, g->kvff, g->kaff);
    if (g->servo_frames < 1 || g->servo_frames > 1000)
        return hb_err_set(e, -EINVAL, "ctrld servo_frames %d: must lie in 1 .. 1000",
                           g->servo_frames);
    if (o->ctrl_hz > 0 && *ctrl_every != g->servo_frames)
        return hb_err_set(e, -EINVAL,
                           "controller rate %g Hz: ctrld runs every servo_frames = %d "
                           "samples (%g Hz); leave the rate out",
                           o->ctrl_hz, g->servo_frames, o->rate_hz / g->servo_frames);
    *ctrl_every = g->servo_frames;
    *ctrl_hz = o->rate_hz / g->servo_frames;
    return 0;
}

/* One run's pieces, from its options to its open record. */
struct run {
    const struct indsim_opts *o;
    struct indsim_truth t;
    struct indsim_axis *a;
    struct indsim_profile_plan *plan; /* the reference: the profile's plan, */
    struct indsim_ref *ref;           /* or --ref's file */
    int64_t n, ctrl_every;            /* samples; samples per controller output */
    double ctrl_hz;
    const char *csv_path;
    char *part, *buf; /* the record's name while written, and its stdio buffer */
    FILE *f;
};

/* Sets r's reference and length: --ref's file, whose samples stay in the stroke and
 * whose start is the axis's, or else the profile over the duration. 0, or negative with e
 * set. */
static int64_t plan_reference(struct run *r, struct hb_err *e)
{
    const struct indsim_opts *o = r->o;
    int64_t rc;
    if (!o->ref_path) {
        if ((rc = indsim_profile_new(&r->plan, o, &r->t, e)) < 0)
            return rc;
        r->n = llround(o->duration_s * o->rate_hz);
        return 0;
    }
    if ((rc = indsim_ref_load(&r->ref, o->ref_path, o->rate_hz, e)) < 0)
        return rc;
    const struct indsim_ref *ref = r->ref;
    for (int64_t k = 0; k < ref->n; k++)
        if (!(ref->x_m[k] >= 0 && ref->x_m[k] <= r->t.stroke_m))
            return hb_err_set(e, -EINVAL,
                               "%s:%lld: x_ref_m = %.9g: outside the stroke 0 .. %g m",
                               o->ref_path, (long long)k + 2, ref->x_m[k], r->t.stroke_m);
    /* The axis starts at rest where the reference starts. */
    r->t.x0_m = ref->x_m[0];
    r->n = ref->n;
    return 0;
}

/* Creates the record as csv_path.part with a 1 MiB buffer and writes its header: written
 * beside and renamed at the end, a failed or interrupted run leaves no truncated record
 * under the name asked for. 0, or negative with e set. */
static int64_t open_part(struct run *r, struct hb_err *e)
{
    size_t plen = strlen(r->csv_path) + sizeof ".part";
    r->part = malloc(plen);
    r->buf = malloc(1 << 20);
    if (!r->part || !r->buf)
        return hb_err_set(e, -ENOMEM, "out of memory");
    snprintf(r->part, plen, "%s.part", r->csv_path);
    r->f = fopen(r->part, "w");
    if (!r->f)
        return hb_err_set(e, -errno, "%s: cannot create: %s", r->part, strerror(errno));
    setvbuf(r->f, r->buf, _IOFBF, 1 << 20);
    fprintf(r->f, "t_s,u_V,x_motor_m%s,x_ref_m%s\n",
            r->o->sensors == INDSIM_ONE_NONE ? "" : ",x_table_m",
            r->o->true_table ? ",x_table_true_m" : "");
    return 0;
}

/* The DAQ's timestamp of sample k, due at tk: its clock starts the record, so row 0 is
 * its origin and only later rows jitter. */
static double stamp(const struct indsim_opts *o, uint64_t seed, int64_t k, double tk)
{
    if (k == 0 || !(o->jitter_ns > 0))
        return tk;
    double j = o->jitter == INDSIM_JITTER_GAUSS ? rng_gauss(seed, k, STREAM_JITTER)
                                                : 2 * rng_uniform(seed, k, STREAM_JITTER) - 1;
    return tk + o->jitter_ns * 1e-9 * j;
}

/* Writes one row: the sensors' columns as o->sensors asks, then the exact table position
 * with --true-table. */
static void write_row(FILE *f, const struct indsim_opts *o, double ts, double u, double q,
                      double sc, double xr, double x_true)
{
    switch (o->sensors) {
    case INDSIM_SENSORS_BOTH:
        fprintf(f, "%.15g,%.10g,%.13g,%.13g,%.13g", ts, u, q, sc, xr);
        break;
    case INDSIM_ONE_NONE:
        fprintf(f, "%.15g,%.10g,%.13g,%.13g", ts, u, q, xr);
        break;
    case INDSIM_ONE_EMPTY:
        fprintf(f, "%.15g,%.10g,%.13g,,%.13g", ts, u, q, xr);
        break;
    case INDSIM_ONE_EQUAL:
        fprintf(f, "%.15g,%.10g,%.13g,%.13g,%.13g", ts, u, q, q, xr);
        break;
    }
    if (o->true_table)
        fprintf(f, ",%.15g", x_true);
    fputc('\n', f);
}

/* Runs the closed loop over r's n samples, writing each row to r->f, and gives the
 * record's figures in s: n, or negative with e set. */
static int64_t simulate(struct run *r, struct indsim_stats *s, struct hb_err *e)
{
    const struct indsim_opts *o = r->o;
    struct ctrl c;
    ctrl_init(&c, o, &r->t, r->ctrl_hz);
    uint64_t seed = o->seed ^ SEED_SALT;
    double dt = 1.0 / o->rate_hz, fe2 = 0, u_ctrl = 0;
    int64_t nfe = 0, nstuck = 0, rc;
    double start_s = r->ref ? 0 : o->start_s;
    bool fb_scale = o->controller == INDSIM_CTRL_CTRLD && o->ctrld.loop == INDSIM_LOOP_FULL;
    for (int64_t k = 0; k < r->n; k++) {
        double tk = (double)k * dt, q, sc, xr, vr, ar;
        indsim_axis_read(r->a, o, &q, &sc);
        if (r->ref)
            xr = r->ref->x_m[k], vr = r->ref->v_mps[k], ar = r->ref->a_mps2[k];
        else
            indsim_profile_at(r->plan, tk, &xr, &vr, &ar);
        /* A slower controller's output is held between its ticks; the drive's ADC still
         * samples it (and its noise) every sample. */
        if (k % r->ctrl_every == 0)
            u_ctrl = ctrl_step(&c, q, sc, xr, vr, ar);
        double u = adc(o, u_ctrl, seed, k);
        struct indsim_state xs;
        indsim_axis_state(r->a, &xs);
        write_row(r->f, o, stamp(o, seed, k, tk), u, q, sc, xr, xs.x_table_m);

        if (tk >= start_s) {
            double fe = xr - (fb_scale ? sc : q);
            s->fe_peak_m = fmax(s->fe_peak_m, fabs(fe));
            fe2 += fe * fe;
            nfe++;
            nstuck += fabs(xs.v_mps) < 1e-5;
        }
        s->u_peak_v = fmax(s->u_peak_v, fabs(u));
        s->saturated += fabs(u) >= U_MAX_V;
        if ((rc = indsim_axis_advance(r->a, u, e)) < 0)
            return rc;
    }
    if (fflush(r->f) != 0 || ferror(r->f))
        return hb_err_set(e, -EIO, "%s: write failed: %s", r->csv_path, strerror(errno));
    struct indsim_state xs;
    indsim_axis_state(r->a, &xs);
    s->rows = r->n;
    s->fe_rms_m = nfe ? sqrt(fe2 / (double)nfe) : 0;
    s->stuck_fraction = nfe ? (double)nstuck / (double)nfe : 0;
    s->steps = xs.steps;
    s->rejected = xs.rejected;
    return r->n;
}

/* Ends run r whose outcome is rc: a complete record takes its name, a failed one is
 * removed, and everything r holds is freed. rc, or the close's or rename's failure. */
static int64_t run_end(struct run *r, int64_t rc, struct hb_err *e)
{
    if (r->f && fclose(r->f) != 0 && rc >= 0)
        rc = hb_err_set(e, -EIO, "%s: write failed: %s", r->part, strerror(errno));
    if (r->f && rc >= 0 && rename(r->part, r->csv_path) != 0)
        rc = hb_err_set(e, -errno, "%s: cannot rename to %s: %s", r->part, r->csv_path,
                         strerror(errno));
    if (r->f && rc < 0)
        unlink(r->part);
    free(r->part);
    free(r->buf);
    indsim_axis_free(r->a);
    indsim_profile_free(r->plan);
    indsim_ref_free(r->ref);
    return rc;
}

int64_t indsim_run_stats(const struct indsim_opts *o, const char *csv_path,
                         struct indsim_stats *st, struct hb_err *e)
{
    struct run r = {.o = o, .csv_path = csv_path};
    struct indsim_stats s = {0};
    int64_t rc;

    if ((rc = check_run(o, &r.ctrl_hz, &r.ctrl_every, e)) < 0)
        return rc;
    if ((rc = indsim_truth_resolve(o, &r.t, e)) < 0)
        return rc;
    if ((rc = plan_reference(&r, e)) >= 0 && (rc = indsim_axis_new(&r.a, &r.t, o, e)) >= 0) {
        if (r.n < 1)
            rc = hb_err_set(e, -EINVAL, "duration %g s at %g Hz gives no sample",
                             o->duration_s, o->rate_hz);
        else if ((rc = open_part(&r, e)) >= 0)
            rc = simulate(&r, &s, e);
    }
    rc = run_end(&r, rc, e);
    if (st && rc >= 0)
        *st = s;
    return rc;
}
