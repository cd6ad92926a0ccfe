/* The feed-drive model: eqs. 1-3 integrated with a second-order one-evaluation scheme,
 * stick/slip and end stops between substeps, eq. 9, backlash, lead error and the
 * encoder models per frame. docs/model.md derives the scheme, its order and error. */
#include "plant/plant.h"

#include <errno.h>
#include <math.h>
#include <string.h>

/* ---------------------------------------------------------------------------------- */
/* Eq. 3 and its Stribeck term                                                        */
/* ---------------------------------------------------------------------------------- */

/* The Stribeck term S = (Fs - Fc) exp(-|v/vs|) is carried from substep to substep as
 * S(v + dv) = S(v) exp(-dr), dr = d|v/vs| = kdr dv, with exp(-dr) from a short series
 * while |dr| is small. exp() runs when the step is larger, every E_RESYNC substeps (so
 * rounding cannot pile up beyond E_RESYNC * 2 ulp), and when the term comes back from
 * below its relevance bound. This keeps exp() off the per-substep dependency chain;
 * docs/model.md, "Cost". */
#define E_RESYNC 64
#define DR_SMALL (1.0 / 256) /* degree-5 series: error d^6/6! <= 4.9e-18 */
#define DR_LARGE (1.0 / 16)  /* degree-8 series: error d^9/9! <= 4.0e-17 */

/* exp(-d) for |d| <= 1/256; truncation far below half an ulp of the result (>= 0.996).
 * Estrin's grouping: three levels instead of Horner's five dependent steps. */
static inline double exp_neg_tiny(double d)
{
    double d2 = d * d, d4 = d2 * d2;
    return ((1.0 - d) + d2 * (1.0 / 2 - d * (1.0 / 6))) + d4 * (1.0 / 24 - d * (1.0 / 120));
}

/* exp(-d) for |d| <= 1/16; truncation 4.0e-17, below half an ulp of the result. */
static inline double exp_neg_small(double d)
{
    double d2 = d * d, d4 = d2 * d2;
    double a = 1.0 - d;
    double b = 1.0 / 2 - d * (1.0 / 6);
    double c = 1.0 / 24 - d * (1.0 / 120);
    double f = 1.0 / 720 - d * (1.0 / 5040);
    return (a + d2 * b) + d4 * ((c + d2 * f) + d4 * (1.0 / 40320));
}

/* Direction constants of eq. 3 for idx 0 (v > 0) or 1 (v < 0), with the switches. */
static void make_dir(const struct plant_params *p, int idx, struct plant_dir *d)
{
    double sgn = idx ? -1.0 : 1.0;
    double fc, fs, vs, mu;
    if (!idx) {
        fc = p->fc_pos_n, fs = p->fs_pos_n, vs = p->vs_pos_mps, mu = p->muv_pos_nspm;
    } else if (p->friction_asymmetry) {
        fc = p->fc_neg_n, fs = p->fs_neg_n, vs = p->vs_neg_mps, mu = p->muv_neg_nspm;
    } else {
        /* friction_asymmetry off: the negative branch mirrors the positive one */
        fc = -p->fc_pos_n, fs = -p->fs_pos_n, vs = -p->vs_pos_mps, mu = p->muv_pos_nspm;
    }
    memset(d, 0, sizeof *d);
    d->fc = p->coulomb ? fc : 0.0;
    d->ds = p->stribeck ? fs - fc : 0.0;
    d->mu = p->viscous ? mu : 0.0;
    /* Table 1 prints vs negative for the negative direction; with exp(-|v|/vs) as
     * typeset that term would grow without bound, so the exponent is read as
     * -|v / vs| (docs/model.md, eq. 3). */
    d->inv_vs = 1.0 / fabs(vs);
    d->kdr = sgn * d->inv_vs;
    d->kq = -d->kdr;
    d->fbreak = d->fc + d->ds;
    if (d->ds == 0) {
        d->r_skip = -1; /* no Stribeck term: never computed */
    } else if (d->fc != 0) {
        /* |ds| exp(-r) < 2^-54 |fc| <= half an ulp of |Ff| (|Ff| >= |fc|: all terms of a
         * direction have the same sign), so dropping the term changes nothing. */
        d->r_skip = fmax(0.0, log(fabs(d->ds) / fabs(d->fc)) + 54 * M_LN2);
    } else {
        d->r_skip = 700; /* no Coulomb floor to compare with: keep it to near underflow */
    }
    d->s_skip = d->r_skip < 0 ? 0.0 : fabs(d->ds) * exp(-d->r_skip);
}

double plant_friction_n(const struct plant_params *p, double v_mps)
{
    /* Eq. 3 as printed: the first branch holds for v >= 0. */
    struct plant_dir d;
    make_dir(p, v_mps >= 0 ? 0 : 1, &d);
    return d.fc + d.mu * v_mps + d.ds * exp(-fabs(v_mps) * d.inv_vs);
}

double plant_breakaway_n(const struct plant_params *p, int dir)
{
    struct plant_dir d;
    make_dir(p, dir >= 0 ? 0 : 1, &d);
    return d.fbreak;
}

double plant_compliance_m_per_n(const struct plant_params *p, double x_m)
{
    /* Eq. 9's bracket; eqs. 10-11 give C1 and C2 from the screw and coupling stiffness. */
    return p->compliance ? p->c1_per_n * (p->lt_m - x_m) + p->c2_m_per_n : 0.0;
}

double plant_delay_max_s(double frame_s)
{
    return PLANT_DELAY_MAX_FRAMES * frame_s;
}

/* ---------------------------------------------------------------------------------- */
/* Table side: deflection, backlash, lead error                                        */
/* ---------------------------------------------------------------------------------- */

/* Table position for nut position y: y plus the lead error, periodic in y. */
static inline double lead_table(const struct plant *pl, double y)
{
    if (!pl->p.lead_error)
        return y;
    return y + pl->p.lead_error_m * sin(pl->lead_k * y + pl->p.lead_error_phase_rad);
}

/* The y with lead_table(y) = t. Fixed-point iteration: the map contracts by
 * 2 pi A / P < 1 (plant_params_check), so it reaches the nearest double. */
static double lead_inverse(const struct plant *pl, double t)
{
    double y = t;
    for (int i = 0; i < 200 && pl->p.lead_error; i++) {
        double ny = t - (lead_table(pl, y) - y);
        if (ny == y)
            break;
        y = ny;
    }
    return y;
}

/* Cogging force at motor position x (table-equivalent): a ripple periodic in the
 * motor angle theta = 2 pi x / Lb, cogging_per_rev periods per revolution. */
static inline double cogging_n(const struct plant *pl, double x)
{
    return pl->p.cogging_n * sin(pl->cog_k * x + pl->p.cogging_phase_rad);
}

/* Force that winds coupling and screw: eq. 9's Ms a + Ff. By eq. 1 it equals the drive
 * force plus cogging, sliding or stuck; it also carries the offset force and an end
 * stop's reaction, both of which act on the table (docs/model.md, "Deflection"). */
static inline double wind_force(const struct plant *pl, double u, double x)
{
    return pl->p.cogging ? u + cogging_n(pl, x) : u;
}

/* Eq. 9, delta_t = f [C1 (Lt - x_t) + C2], where x_t = x - delta_t is the nut position
 * (the table position without backlash and lead error). Linear in x_t, so solved
 * exactly: x_t = (x - f (C1 Lt + C2)) / (1 - f C1). Backlash and lead error move the
 * table from x_t by micrometres; C1 times that times f is below 1e-10 m. */
static inline double deflection(const struct plant *pl, double f, double x)
{
    double c1 = pl->comp_c1, c2 = pl->comp_c2, lt = pl->p.lt_m;
    double xt = (x - f * (c1 * lt + c2)) / (1.0 - f * c1);
    return f * (c1 * (lt - xt) + c2);
}

/* Backlash: the play operator between the screw (motor position minus wind-up) and
 * the nut. The nut follows only while the screw pushes against one side of the gap.
 * Within a frame the screw position is monotone between zero-velocity events, so
 * applying the operator at those events and at both ends of each frame (the wind-up
 * jumps with the drive force at frame boundaries) is exact. Without backlash the nut
 * position is set at the end of each frame. */
static inline void play_apply(struct plant *pl, double p)
{
    struct plant_state *s = &pl->s;
    double hp = pl->half_play;
    if (hp == 0)
        s->play_m = p;
    else if (s->play_m < p - hp)
        s->play_m = p - hp;
    else if (s->play_m > p + hp)
        s->play_m = p + hp;
}

static inline void play_update(struct plant *pl, double u)
{
    if (pl->half_play == 0)
        return;
    double x = pl->s.x_m;
    play_apply(pl, x - deflection(pl, wind_force(pl, u, x), x));
}

/* ---------------------------------------------------------------------------------- */
/* Stick, slip and end stops                                                          */
/* ---------------------------------------------------------------------------------- */

/* Direction in which the applied force f breaks the axis loose: +1, -1 or 0. An end
 * stop blocks the direction into it (the stop takes what static friction cannot). */
static inline int breakaway_dir(const struct plant *pl, double f)
{
    if (f > pl->dir[0].fbreak && pl->s.stop != 1)
        return 1;
    if (f < pl->dir[1].fbreak && pl->s.stop != -1)
        return -1;
    return 0;
}

/* Puts the axis against an end stop: a hard stop, the kinetic energy is gone. */
static void hit_stop(struct plant *pl, double u, int side)
{
    struct plant_state *s = &pl->s;
    s->x_m = side < 0 ? pl->x_lo : pl->x_hi;
    s->stop = side, s->stuck = 1, s->v_mps = 0;
    play_update(pl, u);
}

/* Clamps the axis at an end stop it passed; returns 1 when it did. */
static int clamp_stop(struct plant *pl, double u)
{
    if (pl->s.x_m < pl->x_lo)
        hit_stop(pl, u, -1);
    else if (pl->s.x_m > pl->x_hi)
        hit_stop(pl, u, 1);
    else
        return 0;
    return 1;
}

/* ---------------------------------------------------------------------------------- */
/* The integrator                                                                     */
/* ---------------------------------------------------------------------------------- */

/* Coefficients of one step of length h (see step_v). */
struct step_k {
    double h, hm; /* h, h / Ms */
    double omq;   /* 1 - h mu / (2 Ms) */
    double kqh;   /* h kq / (2 Ms) */
    double hkdr;  /* h kdr / Ms */
};

static inline struct step_k step_coeffs(const struct plant *pl, const struct plant_dir *d,
                                        double h)
{
    double hm = h * pl->inv_mass;
    return (struct step_k){h, hm, 1.0 - 0.5 * hm * d->mu, 0.5 * hm * d->kq, hm * d->kdr};
}

/* One step of length h from (x, v) with Stribeck term s under applied force f. With
 * a(v) = (f - Ff(v)) / Ms (eqs. 1, 3):
 *   dv = h a(v) (1 - q),  q = h Ff'(v) / (2 Ms),     x1 = x + h (v + v1) / 2
 * i.e. v1 = v + h a + (h^2/2) a a'(v): the second-order Taylor step, which is the
 * linearly implicit trapezoid h a / (1 + q) to O(h^3); x gets the trapezoid rule.
 * One friction evaluation, no exp(); docs/model.md, "Integrator". Also returns the
 * change of |v/vs| in *dr, computed beside dv rather than after it (shorter chain). */
static inline double step_v(const struct plant_dir *d, const struct step_k *k, double f,
                            double x, double v, double s, double *x1, double *v1, double *dr)
{
    double g = (f - (d->fc + d->mu * v)) - s; /* Ms a = f - Ff, eq. 1 with eq. 3 */
    double omq = k->omq - k->kqh * s;         /* 1 - q; Ff' = mu + kq s */
    double dv = (k->hm * g) * omq;
    *dr = (k->hkdr * g) * omq;
    *v1 = v + dv;
    *x1 = x + k->h * v + 0.5 * k->h * dv;
    return dv;
}

/* The Stribeck term for v1 = v + dv, d|v/vs| = dr, in direction d (see E_RESYNC). */
static inline double stribeck_next(const struct plant_dir *d, double s, double v1, double dr,
                                   int32_t *age)
{
    if (s != 0 && *age < E_RESYNC) {
        /* The relevance bound is checked at the resync below, not here: a term that
         * sinks under it lives on for at most E_RESYNC steps, changing nothing. */
        double adr = fabs(dr);
        if (adr <= DR_SMALL) {
            ++*age;
            return s * exp_neg_tiny(dr);
        }
        if (adr <= DR_LARGE) {
            ++*age;
            return s * exp_neg_small(dr);
        }
    }
    double r1 = d->kdr * v1; /* |v1 / vs| while v1 has the direction's sign */
    *age = 0;
    return r1 < d->r_skip ? d->ds * exp(-r1) : 0.0;
}

/* Starts motion from rest in direction sgn under applied force f and integrates the
 * remaining time h of the substep. */
static void depart(struct plant *pl, double u, int sgn, double f, double h)
{
    struct plant_state *s = &pl->s;
    s->stuck = 0, s->stop = 0;
    s->dir = sgn > 0 ? 0 : 1;
    s->v_mps = 0;
    const struct plant_dir *d = &pl->dir[s->dir];
    s->f_str = d->ds; /* exp(-0) = 1: the Stribeck term at rest, exactly */
    s->e_age = 0;
    if (h <= 0)
        return;
    double x1, v1, dr;
    struct step_k k = step_coeffs(pl, d, h);
    step_v(d, &k, f, s->x_m, 0.0, s->f_str, &x1, &v1, &dr);
    /* From rest with |f| above break-away the step has the sign of f: no crossing. */
    s->x_m = x1, s->v_mps = v1;
    s->f_str = stribeck_next(d, s->f_str, v1, dr, &s->e_age);
    clamp_stop(pl, u);
}

/* The rare outcomes of a substep from the state's (x0, v0): the velocity reached zero
 * inside it, or the position passed an end stop. */
static void substep_event(struct plant *pl, double u, double f, double v1, double x1)
{
    struct plant_state *s = &pl->s;
    double v0 = s->v_mps;
    double sgn = s->dir ? -1.0 : 1.0;
    if (sgn * v1 <= 0) {
        /* Zero crossing: v is linear in t to first order within the step, so v = 0 at
         * tau = dt v0 / (v0 - v1); x advances by the trapezoid over [0, tau]. */
        double tau = v0 != v1 ? pl->dt_s * v0 / (v0 - v1) : 0.0;
        if (!(tau >= 0 && tau <= pl->dt_s))
            tau = pl->dt_s;
        s->x_m += 0.5 * tau * v0;
        s->v_mps = 0;
        s->stuck = 1;
        if (clamp_stop(pl, u))
            return;
        play_update(pl, u); /* an extremum of the screw position */
        /* Stuck at v = 0: static friction holds unless f exceeds the break-away force;
         * then the axis reverses (or goes on) at once, for the rest of the step. */
        int d = breakaway_dir(pl, f);
        if (d)
            depart(pl, u, d, f, pl->dt_s - tau);
        return;
    }
    /* End stop passed while moving. */
    s->x_m = x1, s->v_mps = v1;
    clamp_stop(pl, u);
}

/* n substeps with drive force u. cog is a compile-time constant at both call sites, so
 * the usual case gets a loop without the cogging evaluation. */
static inline __attribute__((always_inline)) void run(struct plant *pl, double u, int n,
                                                      const bool cog)
{
    struct plant_state *s = &pl->s;
    const double dt = pl->dt_s;
    const double f0 = u - pl->f_offset;
    const double x_lo = pl->x_lo, x_hi = pl->x_hi;
    double f = f0;
    int i = 0;
    while (i < n) {
        if (s->stuck) {
            if (cog)
                f = f0 + cogging_n(pl, s->x_m);
            int d = breakaway_dir(pl, f);
            if (!d) {
                /* The applied force is constant while the axis stands (u is constant in
                 * a frame, cogging depends on x alone): stuck for the rest of the frame. */
                break;
            }
            depart(pl, u, d, f, dt);
            i++;
            continue;
        }
        /* Moving: the state in locals for the hot loop. */
        double x = s->x_m, v = s->v_mps, st = s->f_str;
        int32_t age = s->e_age;
        const struct plant_dir *d = &pl->dir[s->dir];
        const struct step_k k = {dt, pl->dt_m, d->omq, d->kqh, d->hkdr};
        const double sgn = s->dir ? -1.0 : 1.0;
        for (; i < n; i++) {
            if (cog) /* at the midpoint position: keeps the x-dependence second order */
                f = f0 + cogging_n(pl, x + 0.5 * dt * v);
            double x1, v1, dr;
            step_v(d, &k, f, x, v, st, &x1, &v1, &dr);
            if (__builtin_expect(sgn * v1 <= 0 || x1 < x_lo || x1 > x_hi, 0)) {
                s->x_m = x, s->v_mps = v, s->f_str = st, s->e_age = age;
                substep_event(pl, u, f, v1, x1);
                i++;
                goto reload;
            }
            st = stribeck_next(d, st, v1, dr, &age);
            x = x1, v = v1;
        }
        s->x_m = x, s->v_mps = v, s->f_str = st, s->e_age = age;
    reload:;
    }
}

static void run_plain(struct plant *pl, double u, int n)
{
    run(pl, u, n, false);
}

static void run_cogging(struct plant *pl, double u, int n)
{
    run(pl, u, n, true);
}

/* End-stop limits of the motor position for drive force u. The stops hold the table:
 * at the lower stop the nut sits at y_lo, the screw (engaged downwards) half a gap
 * below it, and the motor a wind-up delta_t = f C(x_t) beyond that: pressed harder,
 * the motor winds further while the table stays. */
static inline void stop_limits(struct plant *pl, double u)
{
    if (!pl->p.endstops)
        return; /* +-inf from plant_init */
    double plo = pl->stop_p[0], phi = pl->stop_p[1], clo = pl->stop_c[0], chi = pl->stop_c[1];
    pl->x_lo = plo + u * clo;
    pl->x_hi = phi + u * chi;
    if (pl->p.cogging) {
        /* The cogging force at the stop winds the screw too; one fixed-point round
         * (contraction C * d(cogging)/dx ~ 1e-2) leaves a sub-nanometre error. */
        pl->x_lo = plo + (u + cogging_n(pl, pl->x_lo)) * clo;
        pl->x_hi = phi + (u + cogging_n(pl, pl->x_hi)) * chi;
    }
}

/* A frame (or a single step) with drive force u: the stop limits and the backlash for
 * the new force, n substeps, and the nut position at the end. Returns delta_t. */
static double advance(struct plant *pl, double u, int n)
{
    struct plant_state *s = &pl->s;
    stop_limits(pl, u);
    /* Against a stop the motor follows the wind-up of the new force; a force change
     * that winds the table into a stop puts it there. */
    if (s->stop < 0 || s->x_m < pl->x_lo)
        hit_stop(pl, u, -1);
    else if (s->stop > 0 || s->x_m > pl->x_hi)
        hit_stop(pl, u, 1);
    else
        play_update(pl, u);
    if (n > 0) {
        if (pl->p.cogging)
            run_cogging(pl, u, n);
        else
            run_plain(pl, u, n);
        s->steps += n;
    }
    double defl = deflection(pl, wind_force(pl, u, s->x_m), s->x_m);
    play_apply(pl, s->x_m - defl);
    return defl;
}

void plant_step(struct plant *pl, double u_v, bool enable)
{
    /* Eq. 2: u = Vtc Kt 2 pi / Lb; a disabled drive produces no force. */
    advance(pl, enable ? pl->k_u * u_v : 0.0, 1);
}

/* floor(q) as an integer count, saturated instead of undefined beyond int64. Inside
 * the range the truncation is floor(q) for q >= 0, and below zero it is that or one
 * more (beyond 2^52 every double is whole); without SSE4.1 that is cheaper than
 * floor(), and for the usual positive count it is one conversion on the path from
 * the plant's position to the controller. */
static inline int64_t count_floor(double q)
{
    if (q >= 0 && q < 9.2e18)
        return (int64_t)q;
    if (q < 0 && q > -9.2e18) {
        int64_t i = (int64_t)q;
        return (double)i > q ? i - 1 : i;
    }
    return q >= 9.2e18 ? INT64_MAX : INT64_MIN; /* NaN: INT64_MIN */
}

/* The linear-scale reading: with feedback_delay, a ring of one table position per
 * frame, read at a fractional frame delay by linear interpolation. */
static double scale_delayed(struct plant *pl, double x_table, int n, int32_t *flags);

static inline double scale_reading(struct plant *pl, double x_table, int n, int32_t *flags)
{
    return pl->p.feedback_delay ? scale_delayed(pl, x_table, n, flags) : x_table;
}

static double scale_delayed(struct plant *pl, double x_table, int n, int32_t *flags)
{
    struct plant_state *s = &pl->s;
    const struct plant_params *p = &pl->p;
    if (n > 0) {
        if (n != pl->delay_substeps) {
            double d = p->scale_delay_s / (n * pl->dt_s);
            pl->delay_clamped = d > PLANT_DELAY_MAX_FRAMES;
            pl->delay_frames = pl->delay_clamped ? PLANT_DELAY_MAX_FRAMES : d;
            pl->delay_substeps = n;
        }
        s->delay_head = (s->delay_head + 1) % PLANT_DELAY_SLOTS;
        s->delay_m[s->delay_head] = x_table;
    }
    int k = (int)pl->delay_frames;
    double frac = pl->delay_frames - k;
    int i0 = (s->delay_head - k + PLANT_DELAY_SLOTS) % PLANT_DELAY_SLOTS;
    int i1 = (i0 - 1 + PLANT_DELAY_SLOTS) % PLANT_DELAY_SLOTS;
    double x = s->delay_m[i0];
    if (frac != 0)
        x += frac * (s->delay_m[i1] - s->delay_m[i0]);
    if (pl->delay_clamped)
        *flags |= PLANT_FLAG_DELAY_CLAMPED;
    return x;
}

/* The outputs of a frame once the motion is done: eq. 1's acceleration and eq. 3's
 * friction for the state, the table through the play and the lead error, the delay
 * line, the encoders. Shared by plant_frame and plant_frame_follow. */
static void frame_output(struct plant *pl, double u, int n, double defl, struct plant_out *out)
{
    struct plant_state *s = &pl->s;
    const struct plant_params *p = &pl->p;
    double f_app = u - pl->f_offset + (p->cogging ? cogging_n(pl, s->x_m) : 0.0);
    double a, ff;
    if (s->stuck) {
        /* Static friction balances the applied force up to break-away; at an end stop
         * the stop takes the rest. */
        a = 0;
        ff = fmin(fmax(f_app, pl->dir[1].fbreak), pl->dir[0].fbreak);
    } else {
        const struct plant_dir *d = &pl->dir[s->dir];
        ff = (d->fc + d->mu * s->v_mps) + s->f_str; /* eq. 3 */
        a = (f_app - ff) * pl->inv_mass;            /* eq. 1 */
    }
    /* The table trails the motor by delta_t in the direction of the force (eq. 9 and
     * docs/model.md, "Sign of the deflection"), through the play and the lead error. */
    double x_table = lead_table(pl, s->play_m);
    int32_t flags = 0;
    double x_meas = scale_reading(pl, x_table, n, &flags);

    /* Encoders: whole counts of the motor encoder (Lb / 2^20 per count, table-
     * equivalent) and of the scale; the readings in metres are counts times resolution,
     * or the exact positions with quantisation off. */
    out->motor_counts = count_floor(s->x_m / pl->motor_res_m);
    out->scale_counts = count_floor(x_meas / p->scale_res_m);
    if (p->quantisation) {
        out->x_motor_enc_m = (double)out->motor_counts * pl->motor_res_m;
        out->x_scale_m = (double)out->scale_counts * p->scale_res_m;
    } else {
        out->x_motor_enc_m = s->x_m;
        out->x_scale_m = x_meas;
    }

    s->frames += n > 0;
    if (s->stuck)
        flags |= PLANT_FLAG_STUCK;
    if (s->stop < 0)
        flags |= PLANT_FLAG_END_LO;
    if (s->stop > 0)
        flags |= PLANT_FLAG_END_HI;
    out->t_s = (double)s->steps * pl->dt_s;
    out->x_table_m = x_table;
    out->x_motor_m = s->x_m;
    out->v_mps = s->v_mps;
    out->a_mps2 = a;
    out->f_drive_n = u;
    out->f_friction_n = ff;
    out->defl_m = defl;
    out->flags = flags;
}

void plant_frame(struct plant *pl, double u_v, bool enable, int n, struct plant_out *out)
{
    double u = enable ? pl->k_u * u_v : 0.0; /* eq. 2 */
    double defl = advance(pl, u, n);
    frame_output(pl, u, n, defl, out);
}

void plant_set_motion(struct plant *pl, double x_motor_m, double v_mps)
{
    struct plant_state *s = &pl->s;
    s->x_m = x_motor_m;
    s->v_mps = v_mps;
    s->stop = 0;
    s->e_age = 0;
    if (v_mps == 0) {
        /* At rest: static friction holds until the next substep finds the applied
         * force beyond break-away (run() then departs, setting the Stribeck term). */
        s->stuck = 1;
        s->f_str = 0;
        return;
    }
    s->stuck = 0;
    s->dir = v_mps > 0 ? 0 : 1;
    /* The Stribeck term as stribeck_next() computes it at a resync: exactly eq. 3's,
     * or 0 beyond the relevance bound. */
    const struct plant_dir *d = &pl->dir[s->dir];
    double r = d->kdr * v_mps; /* |v / vs| */
    s->f_str = r < d->r_skip ? d->ds * exp(-r) : 0.0;
}

void plant_frame_follow(struct plant *pl, double x_motor_m, double v_mps, double u_v,
                        bool enable, int n, struct plant_out *out)
{
    struct plant_state *s = &pl->s;
    double u = enable ? pl->k_u * u_v : 0.0; /* eq. 2 */
    /* As advance(): the wind-up jumps with the new force at the frame boundary, with
     * the motor still where the previous frame left it. */
    play_update(pl, u);
    plant_set_motion(pl, x_motor_m, v_mps);
    if (n > 0)
        s->steps += n;
    /* The play operator at the frame's end is exact while the screw position is
     * monotone within the frame; at a reversal inside the frame the extremum is missed
     * by at most the distance travelled after it (a dt^2 / 8, below 1e-9 m for the
     * accelerations of a feed drive at 10 kHz). */
    double defl = deflection(pl, wind_force(pl, u, x_motor_m), x_motor_m);
    play_apply(pl, x_motor_m - defl);
    frame_output(pl, u, n, defl, out);
}

void plant_reset(struct plant *pl)
{
    struct plant_state *s = &pl->s;
    memset(s, 0, sizeof *s);
    /* At rest with no force: no wind-up, the nut centred in the backlash gap. */
    s->x_m = lead_inverse(pl, pl->p.x0_m);
    s->play_m = s->x_m;
    s->stuck = 1;
    stop_limits(pl, 0.0);
    if (s->x_m <= pl->x_lo)
        s->x_m = pl->x_lo, s->stop = -1;
    else if (s->x_m >= pl->x_hi)
        s->x_m = pl->x_hi, s->stop = 1;
    double x_table = lead_table(pl, s->play_m);
    for (int i = 0; i < PLANT_DELAY_SLOTS; i++)
        s->delay_m[i] = x_table; /* before any history, the scale reads the start */
    pl->delay_substeps = 0;
    pl->delay_clamped = 0;
    pl->delay_frames = 0;
}

int plant_init(struct plant *pl, const struct plant_params *p, double dt_s, struct hb_err *e)
{
    int rc = plant_params_check(p, e);
    if (rc < 0)
        return rc;
    if (!(dt_s > 0 && isfinite(dt_s)))
        return hb_err_set(e, -EINVAL,
                           "plant step dt_s = %g: must be a positive number of "
                           "seconds (1/plant_hz)",
                           dt_s);
    memset(pl, 0, sizeof *pl);
    pl->p = *p;
    pl->dt_s = dt_s;
    pl->k_u = p->kt_nm_per_v * 2 * M_PI / p->lead_m; /* eq. 2 */
    pl->inv_mass = 1.0 / p->mass_kg;
    pl->dt_m = dt_s * pl->inv_mass; /* as step_coeffs() computes it */
    pl->f_offset = p->offset_force ? p->offset_force_n : 0.0;
    pl->half_play = p->backlash ? 0.5 * p->backlash_m : 0.0;
    pl->comp_c1 = p->compliance ? p->c1_per_n : 0.0;
    pl->comp_c2 = p->compliance ? p->c2_m_per_n : 0.0;
    pl->cog_k = 2 * M_PI * (double)p->cogging_per_rev / p->lead_m;
    pl->lead_k = 2 * M_PI / p->lead_error_period_m;
    pl->motor_res_m = p->lead_m / (double)p->motor_counts_per_rev;
    for (int i = 0; i < 2; i++) {
        make_dir(p, i, &pl->dir[i]);
        struct step_k k = step_coeffs(pl, &pl->dir[i], dt_s);
        pl->dir[i].omq = k.omq, pl->dir[i].kqh = k.kqh, pl->dir[i].hkdr = k.hkdr;
    }

    /* The scheme's weight q = dt Ff'(v) / (2 Ms) must stay small for its error bound
     * to hold (docs/model.md, "Integrator"); |Ff'| is at most mu + |Fs - Fc| / |vs|
     * (the Stribeck slope at v -> 0). */
    double qmax = 0;
    for (int i = 0; i < 2; i++)
        qmax = fmax(qmax,
                    0.5 * pl->dt_m * (pl->dir[i].mu + fabs(pl->dir[i].ds) * pl->dir[i].inv_vs));
    if (qmax > PLANT_Q_MAX)
        return hb_err_set(e, -EINVAL,
                           "plant step dt_s = %g s is too long for mass_kg = %g (%s): "
                           "dt max|dFf/dv| / (2 Ms) = %.3g must be <= %g; use a higher "
                           "plant_hz or check the mass",
                           dt_s, p->mass_kg, p->origin[PLANT_KEY_mass_kg], qmax, PLANT_Q_MAX);

    /* Nut positions with the table at the stops (lead error shifts them). */
    pl->y_lo = lead_inverse(pl, 0.0);
    pl->y_hi = lead_inverse(pl, p->stroke_m);
    /* Screw positions at the stops and eq. 9's compliance there (stop_limits). */
    pl->stop_p[0] = pl->y_lo - pl->half_play;
    pl->stop_p[1] = pl->y_hi + pl->half_play;
    for (int i = 0; i < 2; i++)
        pl->stop_c[i] = pl->comp_c1 * (p->lt_m - pl->stop_p[i]) + pl->comp_c2;
    pl->x_lo = -INFINITY;
    pl->x_hi = INFINITY;
    plant_reset(pl);
    return 0;
}

int plant_end_stop_event(int32_t last_flags, int32_t flags, char *text, size_t len)
{
    const int32_t ends = PLANT_FLAG_END_LO | PLANT_FLAG_END_HI;
    if ((flags & ends) == (last_flags & ends))
        return -1;
    if (!(flags & ends)) {
        snprintf(text, len, "table left the end stop");
        return 0;
    }
    snprintf(text, len, "table at the %s end stop",
             (flags & PLANT_FLAG_END_LO) ? "lower" : "upper");
    return 1;
}
