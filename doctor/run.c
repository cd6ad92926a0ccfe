/* The step loop of hil doctor and the evidence that decides each step.
 *
 * Two regimes have to be served by one rule. On data the model family fits, the
 * residual of the right model is the measurement noise and the question is whether a
 * change is more than noise: the information criterion answers it. On a real record
 * (or data from another simulator) the base model leaves a disagreement that no effect
 * of the vocabulary explains, far above the noise: every candidate that soaks up a
 * little of it then has a huge dBIC, so the criterion decides nothing, and the noise-
 * normalised chi^2 of one channel cannot be compared with the other's. So every test
 * here that ranks or decides is scale-free:
 *
 * - the share of its channel's output error (chi^2, noise included) a candidate
 *   removes: about 1 for a missing effect that dominates, k / N for a fit of noise,
 *   and small for a candidate that soaks up part of a disagreement it does not
 *   explain;
 * - window statistics of the bounded improvement d_w = (a_w - b_w) / (a_w + b_w) in
 *   [-1, 1] (a_w, b_w: the window's chi^2 without and with the candidate), so that a
 *   few windows cannot swing them either way;
 * - held-out halves: fitted on one half of the windows (assigned at random) and scored
 *   on the other, and the other way round, each half on its own;
 * - the two halves' fits agree: the difference of their replays is small against the
 *   candidate's own change of the replay (a test on what the model predicts, not on
 *   parameters that may trade off against each other).
 * The dBIC stays as a floor: whatever else holds, the change must be more than noise.
 *
 * Each step:
 * 1. Screening. Every effect of the vocabulary becomes a candidate on the current
 *    model (switched on, or refit when it is on already), gets initial values from a
 *    linear regression (screen.c) and is fitted alone on its channel's windows of half A.
 *    Half B is its first held-out test.
 * 2. Confirmation, in order of the held-out share, of the candidates that pass the
 *    screening's tests, every channel competing on the same scale (a disagreement in
 *    one channel cannot hide an effect in the other): fitted on half B and tested on
 *    half A; refit jointly on all windows with the effects accepted
 *    in earlier steps in the same channel and those it is confounded with, against the
 *    same refit without it; the halves compared; a clear margin over its look-alike.
 *    The first candidate that passes every test is the step, if its replay of the whole
 *    record shrinks the gap: the scores are Winsorised over windows, the gap is not,
 *    and a candidate that throws a few windows far off can pass the one and grow the
 *    other.
 * 3. With none, the loop ends; what is left is reported as unexplained: how big, where
 *    (the variables and the windows), and the best candidate that did not explain it.
 */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "doctor/priv.h"

#define CONFIRM 4 /* candidates confirmed per step at most */
/* A window moves when the motor goes this fast somewhere in it (a window's moving start,
 * data.c's V_GO). */
#define MOVING_MPS 1e-3
/* Window weights (Winsorising at the window level). In the scores (shares, dBIC), the
 * cap is the channel's ROBUST_Q quantile of the current model's output error per
 * sample (wstats_of): a few windows where the model is far more wrong than anywhere
 * else (a controller's kick at the start, an event the vocabulary does not hold, a
 * stick-slip replay that diverges) cannot decide a score, while an effect spread over
 * more than the top tenth of the windows keeps its full weight. In the fits, the cap is
 * the median (ROBUST_QFIT) of the candidate's own output error at its starting values
 * (fit_weights): every window above it weighs as a typical one, so that a candidate's
 * parameters follow the bulk of the data and not the few places where the model fails
 * for other reasons (a Stribeck refit would otherwise bend itself to mimic pre-sliding
 * dynamics at the reversals). On data the model family fits, the weights do not move
 * the optimum. */
#define ROBUST_Q 0.9
#define ROBUST_QFIT 0.5
#define SCREEN_ITERS 6
#define FIT_ITERS 15
#define HALF_ITERS 8

void doctor_opts_default(struct doctor_opts *o)
{
    *o = (struct doctor_opts){.plant_hz = 0,
                              .window_s = 0.1,
                              .max_steps = 4,
                              .threads = 2,
                              .min_dbic = 10,
                              .min_share = 0.1,
                              .min_eq_share = 0.1,
                              .min_z = 4,
                              .min_z_holdout = 2.8,
                              .max_split = 0.3,
                              .lookalike_margin = 0.05};
}

static double clock_s(clockid_t id)
{
    struct timespec t;
    clock_gettime(id, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int chan_of(int eff)
{
    return doctor_effect_channel(eff) == DOCTOR_CH_TABLE ? DOC_CH_T : DOC_CH_M;
}

/* chi^2 per window and channel of model p (wchi2: 2 * nw), and optionally the
 * normalised residuals of one channel (r: nres). */
static int replay_w(struct doctor_ctx *c, const struct plant_params *p, int ch, double *wchi2,
                    double *r)
{
    return doctor_replay(c, p, DOC_SEL_ALL, ch, r, wchi2, NULL, NULL);
}

static int cmp_dbl(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Winsorising weights of one channel's windows from their chi^2 w (nw): the weight
 * that brings a window's chi^2 per sample down to the q quantile of the windows'. */
static int weights_of(const struct doctor_ctx *c, const double *w, double q, double *om)
{
    size_t nw = c->nw;
    double *r = malloc(nw * sizeof *r);
    if (!r)
        return -ENOMEM;
    for (size_t i = 0; i < nw; i++)
        r[i] = w[i] / (double)(c->w[i].k1 - c->w[i].k0);
    qsort(r, nw, sizeof *r, cmp_dbl);
    double cap = r[(size_t)(q * (double)(nw - 1))];
    for (size_t i = 0; i < nw; i++) {
        double ratio = w[i] / (double)(c->w[i].k1 - c->w[i].k0);
        om[i] = ratio > cap && ratio > 0 ? cap / ratio : 1;
    }
    free(r);
    return 0;
}

/* The scores' caps of the step (c->wcap, chi^2 units per window): ROBUST_Q quantile
 * of the current model's chi^2 per sample, times each window's length. */
static int set_caps(struct doctor_ctx *c, const double *wcur)
{
    size_t nw = c->nw;
    double *r = malloc(nw * sizeof *r);
    if (!r)
        return -ENOMEM;
    for (int ch = 0; ch < 2; ch++) {
        for (size_t i = 0; i < nw; i++)
            r[i] = wcur[ch * nw + i] / (double)(c->w[i].k1 - c->w[i].k0);
        qsort(r, nw, sizeof *r, cmp_dbl);
        double cap = r[(size_t)(ROBUST_Q * (double)(nw - 1))];
        for (size_t i = 0; i < nw; i++)
            c->wcap[ch * nw + i] = cap > 0 ? cap * (double)(c->w[i].k1 - c->w[i].k0) : INFINITY;
    }
    free(r);
    return 0;
}

/* A candidate's fit weights in c->wfit (channel ch; the other channel's are 1): from
 * the window chi^2 of the candidate at its starting values, winit. The windows the
 * candidate leaves far worse than typical (where the model fails for other reasons)
 * weigh as typical ones; a weight from the current model instead would weigh down
 * exactly the windows where the missing effect shows. f gets sqrt(weights) (nw). */
static int fit_weights(struct doctor_ctx *c, int ch, const double *winit, double *f)
{
    int rc = weights_of(c, winit + (ch == DOC_CH_T ? c->nw : 0), ROBUST_QFIT, f);
    if (rc < 0)
        return rc;
    for (size_t i = 0; i < c->nw; i++)
        f[i] = sqrt(f[i]);
    return 0;
}

/* Installs fit weights f for channel ch (NULL: all 1). */
static void use_weights(struct doctor_ctx *c, int ch, const double *f)
{
    for (size_t i = 0; i < 2 * c->nw; i++)
        c->wfit[i] = 1;
    if (f)
        memcpy(c->wfit + (ch == DOC_CH_T ? c->nw : 0), f, c->nw * sizeof *f);
}

/* The equation-error test. The output error of a window replay is where a model's
 * dynamics show, including those the vocabulary does not hold (pre-sliding, frictional
 * lag at a reversal: a Stribeck refit can mimic them there). The force balance of
 * eq. 1 over blocks of steady sliding (screen.c, doctor_force_residual) is another
 * witness of the same motor effects that such dynamics do not enter: a missing effect
 * of the vocabulary shows in both, a candidate that only soaks up unmodelled dynamics
 * makes the force balance worse. */
#define EQ_MIN_BLOCKS 20
/* The blocks' cap: an effect such as the mass shows only in the blocks that accelerate,
 * a few per cent of them on a trapezoidal profile, so the cap is far higher than the
 * windows' and only takes the few outliers (the start's kick, a stick-slip burst). */
#define EQ_Q 0.99

static void eq_set(struct doctor_ctx *c, const struct plant_params *p)
{
    for (size_t b = 0; b < c->nb; b++)
        c->eqw[b] = 1;
    if (c->nb < EQ_MIN_BLOCKS)
        return;
    doctor_force_residual(c, p, c->eq0);
    for (size_t b = 0; b < c->nb; b++)
        c->eqt[b] = c->eq0[b] * c->eq0[b];
    qsort(c->eqt, c->nb, sizeof *c->eqt, cmp_dbl);
    double cap = c->eqt[(size_t)(EQ_Q * (double)(c->nb - 1))];
    for (size_t b = 0; b < c->nb; b++) {
        double e2 = c->eq0[b] * c->eq0[b];
        c->eqw[b] = e2 > cap && e2 > 0 ? cap / e2 : 1;
    }
}

/* The share of the current model's (weighted) equation error that model q removes;
 * NaN where the record has too few sliding blocks to tell. */
static double eq_share_of(struct doctor_ctx *c, const struct plant_params *q)
{
    if (c->nb < EQ_MIN_BLOCKS)
        return NAN;
    doctor_force_residual(c, q, c->eqt);
    double s0 = 0, s1 = 0;
    for (size_t b = 0; b < c->nb; b++)
        s0 += c->eqw[b] * c->eq0[b] * c->eq0[b], s1 += c->eqw[b] * c->eqt[b] * c->eqt[b];
    return s0 > 0 ? 1 - s1 / s0 : 0;
}

static void gap_of(const struct doctor_ctx *c, const double *raw_m, const double *raw_t,
                   struct doctor_gap *g)
{
    double ssm = 0, sst = 0, nm = 0, nt = 0;
    for (size_t k = 0; k < c->d->n; k++) {
        if (isfinite(raw_m[k]))
            ssm += raw_m[k] * raw_m[k], nm++;
        if (isfinite(raw_t[k]))
            sst += raw_t[k] * raw_t[k], nt++;
    }
    double vm = c->sig_m * c->sig_m, vt = c->sig_t * c->sig_t;
    g->rms_motor_um = nm ? sqrt(ssm / nm) * 1e6 : 0;
    g->rms_table_um = nt ? sqrt(sst / nt) * 1e6 : 0;
    g->motor_um = nm ? sqrt(fmax(0, ssm / nm - vm)) * 1e6 : 0;
    g->table_um = nt ? sqrt(fmax(0, sst / nt - vt)) * 1e6 : 0;
    g->total_um =
        nm + nt ? sqrt(fmax(0, (ssm + sst - nm * vm - nt * vt) / (nm + nt))) * 1e6 : 0;
}

/* What model b does against model a over the windows of sel in one channel: the
 * improvement of chi^2 and the share of a's chi^2 it is, both Winsorised at the
 * window caps (a window's change counts with the weight min(1, cap / max(a, b)), its
 * share of the whole as min(a, cap)), so that neither a few windows the candidate
 * fixes nor a few it throws off (a replay of stick-slip can diverge) decide them; and
 * the windows' bounded d_w = (a_w - b_w) / (a_w + b_w): its z (mean over standard
 * error) and the fraction of windows that improve. */
struct wstats {
    double dchi2, share, z, frac;
};

static void wstats_of(const struct doctor_ctx *c, const double *a, const double *b, int sel,
                      int ch, struct wstats *s)
{
    size_t o = ch == DOC_CH_T ? c->nw : 0;
    double dchi = 0, chi = 0, sd = 0, sd2 = 0, nwin = 0, better = 0;
    for (size_t w = 0; w < c->nw; w++) {
        if (!doctor_win_in(c, w, sel))
            continue;
        double A = a[o + w], B = b[o + w], cap = c->wcap[o + w];
        double m = A > B ? A : B, om = m > cap ? cap / m : 1;
        double d = A + B > 0 ? (A - B) / (A + B) : 0;
        dchi += om * (A - B), chi += A < cap ? A : cap;
        sd += d, sd2 += d * d, nwin++;
        better += A > B;
    }
    s->dchi2 = dchi;
    s->share = chi > 0 ? dchi / chi : 0;
    double mean = nwin ? sd / nwin : 0;
    double var = nwin > 1 ? (sd2 - nwin * mean * mean) / (nwin - 1) : 0;
    s->z = var > 0 ? mean / sqrt(var / nwin) : (mean > 0 ? INFINITY : 0);
    s->frac = nwin ? better / nwin : 0;
}

/* Why a replay failed, for a message. */
static const char *replay_why(const struct doctor_ctx *c, int rc)
{
    return rc == -ERANGE   ? c->nonfinite
           : rc == -ENOMEM ? "out of memory"
                           : "the plant rejected the parameters";
}

static void free_trace(struct doctor_trace *t)
{
    free(t->r_motor_m);
    free(t->r_table_m);
    free(t->f_res_n);
    memset(t, 0, sizeof *t);
}

/* One traced model: raw residuals per sample and the force residual per sample. */
static int trace_model(struct doctor_ctx *c, const struct plant_params *p,
                       struct doctor_trace *t, struct doctor_gap *g)
{
    size_t n = c->d->n;
    t->r_motor_m = malloc(n * sizeof(double));
    t->r_table_m = malloc(n * sizeof(double));
    t->f_res_n = malloc(n * sizeof(double));
    double *fb = malloc((c->nb + 1) * sizeof *fb);
    if (!t->r_motor_m || !t->r_table_m || !t->f_res_n || !fb) {
        free(fb);
        return -ENOMEM;
    }
    int rc =
        doctor_replay(c, p, DOC_SEL_ALL, DOC_CH_BOTH, NULL, NULL, t->r_motor_m, t->r_table_m);
    if (rc < 0) {
        free(fb);
        return rc;
    }
    for (size_t k = 0; k < n; k++)
        t->f_res_n[k] = NAN;
    doctor_force_residual(c, p, fb);
    for (size_t b = 0; b < c->nb; b++)
        for (size_t k = c->b[b].ka; k < c->b[b].kb; k++)
            t->f_res_n[k] = fb[b];
    free(fb);
    gap_of(c, t->r_motor_m, t->r_table_m, g);
    return 0;
}

static int fit_set(struct doctor_ctx *c, struct doctor_cand *ks, int nk,
                   const struct plant_params *p0, int sel, int ch, int iters,
                   struct plant_params *out, double *se, struct hb_err *e)
{
    struct doctor_fit f;
    memset(&f, 0, sizeof f);
    f.nb = nk;
    for (int i = 0; i < nk; i++)
        f.k[i] = &ks[i];
    f.p0 = *p0;
    f.sel = sel;
    f.ch = ch;
    f.maxiter = iters;
    int rc = doctor_fit_run(c, &f, e);
    if (rc < 0)
        return rc;
    doctor_fit_params(&f, out);
    if (se) {
        /* doctor_fit_run sorted f.k by effect; hand the errors back in ks's order */
        size_t j = 0;
        for (int b = 0; b < f.nb; b++) {
            size_t base = 0;
            for (int i = 0; i < nk && &ks[i] != f.k[b]; i++)
                base += (size_t)ks[i].np;
            for (int i = 0; i < f.k[b]->np; i++)
                se[base + (size_t)i] = f.se[j++];
        }
    }
    return 0;
}

/* ---------------------------------------------------------------------------------- */
/* Screening                                                                          */
/* ---------------------------------------------------------------------------------- */

struct screened {
    /* k[0] the candidate, k[1..nk-1] the effects refit with it (accepted earlier in its
     * channel, and those it is confounded with), all fitted on half A */
    struct doctor_cand k[DOC_FIT_MAXB];
    int nk;
    struct plant_params p; /* the model with them */
    double dbic;
    struct wstats hb; /* against the current model, on half B (held out) */
    double eq_share;  /* of the equation error (motor effects; NaN: not tested) */
    double *wf;       /* its fit weights (sqrt, per window of its channel; nw) */
    bool ok;           /* fitted (else: not applicable, or the fit failed) */
    bool pass;         /* passed the screening's tests */
    char why[400];
};

static void screen_verdict(const struct doctor_opts *o, struct screened *s)
{
    s->pass = false;
    if (!(s->dbic >= o->min_dbic))
        snprintf(s->why, sizeof s->why, "screening: dBIC %.3g below %.0f (not more than noise)",
                 s->dbic, o->min_dbic);
    else if (!(s->hb.share >= o->min_share))
        snprintf(s->why, sizeof s->why,
                 "screening: removes %.1f %% of its channel's output error on the held-out "
                 "windows, below %.0f %%",
                 100 * s->hb.share, 100 * o->min_share);
    else if (!(s->hb.z >= o->min_z_holdout))
        snprintf(s->why, sizeof s->why, "screening: held-out window z %.2f below %.1f",
                 s->hb.z, o->min_z_holdout);
    else if (!(isnan(s->eq_share) || s->eq_share >= o->min_eq_share))
        snprintf(s->why, sizeof s->why,
                 "screening: contradicted by the force balance of eq. 1 in steady sliding: "
                 "removes %.1f %% of its equation error, below %.0f %%",
                 100 * s->eq_share, 100 * o->min_eq_share);
    else
        s->pass = true;
}

/* The effects refit with candidate eff: those accepted earlier in its channel (a term
 * that stood in for the missing one gives its share back only when refit with it: a
 * viscous coefficient that soaked up Coulomb friction) and those it is confounded with.
 * ks[0] must be set up; returns the set's size. */
static int refit_set(const struct doctor_ctx *c, const struct plant_params *p, int eff,
                     const bool *accepted, struct doctor_cand *ks)
{
    int nk = 1, ch = chan_of(eff);
    int conf[4], nconf = doctor_confounders(eff, p, conf);
    for (int x = 0; x < DOCTOR_N_EFFECTS && nk < DOC_FIT_MAXB; x++) {
        bool want = x != eff && accepted[x] && chan_of(x) == ch;
        for (int i = 0; i < nconf; i++)
            want = want || (conf[i] == x && x != eff);
        if (want && doctor_cand_setup(&ks[nk], x, p, c) == 0)
            nk++;
    }
    return nk;
}

static int screen_one(struct doctor_ctx *c, const struct plant_params *p, int eff,
                      const bool *accepted, const double *wcur, double *wtmp,
                      struct screened *s, struct hb_err *e)
{
    double *wf = s->wf; /* kept across steps: allocated once per effect */
    memset(s, 0, sizeof *s);
    s->wf = wf;
    s->k[0].eff = eff;
    s->dbic = s->eq_share = s->hb.share = s->hb.z = NAN;
    if (chan_of(eff) == DOC_CH_T && !c->has_table)
        return 0;
    if (doctor_cand_setup(&s->k[0], eff, p, c) < 0)
        return 0;
    int rc = doctor_screen_init(c, p, &s->k[0]);
    if (rc < 0)
        return hb_err_set(e, rc, "screening %s", doctor_effect_name(eff));
    s->nk = refit_set(c, p, eff, accepted, s->k);
    if (s->nk > 1 && (rc = doctor_screen_init_set(c, p, s->k, s->nk)) < 0)
        return hb_err_set(e, rc, "screening %s", doctor_effect_name(eff));
    int ch = chan_of(eff);
    struct hb_err fe;
    struct plant_params pi = *p;
    for (int i = 0; i < s->nk; i++)
        doctor_cand_apply(&s->k[i], s->k[i].z, &pi);
    /* The starting values of a motor candidate are the regression of the force balance
     * (screen.c): they remove as much of its equation error as the candidate can. What
     * cannot pass the equation-error test there cannot after an output-error fit either,
     * which only moves away from that optimum: such a candidate is not fitted. */
    if (ch == DOC_CH_M) {
        double eq = eq_share_of(c, &pi);
        if (!isnan(eq) && eq < c->o.min_eq_share) {
            s->eq_share = eq;
            s->dbic = NAN;
            snprintf(s->why, sizeof s->why,
                     "screening: the force balance of eq. 1 in steady sliding shows nothing "
                     "of it (at best %.1f %% of its equation error, below %.0f %%)",
                     100 * eq, 100 * c->o.min_eq_share);
            return 0;
        }
    }
    use_weights(c, ch, NULL);
    if (!s->wf && !(s->wf = malloc(c->nw * sizeof *s->wf)))
        return hb_err_set(e, -ENOMEM, "out of memory");
    if ((rc = replay_w(c, &pi, ch, wtmp, NULL)) == -ENOMEM ||
        (rc == 0 && (rc = fit_weights(c, ch, wtmp, s->wf)) < 0))
        return hb_err_set(e, -ENOMEM, "out of memory");
    if (rc < 0)
        for (size_t i = 0; i < c->nw; i++)
            s->wf[i] = 1;
    /* A table candidate starts from a regression of the table error (or a grid of
     * widths, for the backlash): what it removes there is close to what it can. Far
     * below the share the tests ask for, it is not fitted. */
    if (ch == DOC_CH_T && rc == 0) {
        struct wstats si;
        wstats_of(c, wcur, wtmp, DOC_SEL_ALL, ch, &si);
        if (si.share < 0.25 * c->o.min_share) {
            s->dbic = NAN;
            s->eq_share = NAN;
            snprintf(s->why, sizeof s->why,
                     "screening: at the table error's regression it removes %.2g %% of the "
                     "table channel's output error, far below %.0f %%",
                     100 * si.share, 100 * c->o.min_share);
            return 0;
        }
    }
    use_weights(c, ch, s->wf);
    rc = fit_set(c, s->k, s->nk, p, DOC_SEL_A, ch, SCREEN_ITERS, &s->p, NULL, &fe);
    use_weights(c, ch, NULL);
    if (rc < 0 || (rc = replay_w(c, &s->p, ch, wtmp, NULL)) < 0) {
        if (rc == -ENOMEM)
            return hb_err_set(e, rc, "out of memory in the screening of %s",
                               doctor_effect_name(eff));
        snprintf(s->why, sizeof s->why, "screening: the fit failed: %.300s",
                 fe.msg[0] ? fe.msg : replay_why(c, rc));
        return 0;
    }
    struct wstats all;
    wstats_of(c, wcur, wtmp, DOC_SEL_ALL, ch, &all);
    wstats_of(c, wcur, wtmp, DOC_SEL_B, ch, &s->hb);
    s->dbic = all.dchi2 - s->k[0].np * log((double)c->nres);
    s->eq_share = ch == DOC_CH_M ? eq_share_of(c, &s->p) : NAN;
    s->ok = true;
    screen_verdict(&c->o, s);
    return 0;
}

/* ---------------------------------------------------------------------------------- */
/* Confirmation                                                                       */
/* ---------------------------------------------------------------------------------- */

struct confirm {
    struct doctor_cand k[DOC_FIT_MAXB]; /* [0] the candidate, then the refit set */
    int nk;
    struct doctor_cand ko[DOC_FIT_MAXB]; /* the set fitted on half B */
    struct plant_params po; /* the model with it */
    bool have_b;
    struct plant_params p; /* the joint fit's model */
    double se[DOC_FIT_MAXB * DOC_CAND_MAXP];
    struct doctor_evidence ev;
};

/* Work buffers of the confirmation: per-window chi^2 and residual vectors. */
struct cbuf {
    double *wnull, *wj, *wh;   /* 2 * nw */
    double *rnull, *rj, *re, *ro; /* nres */
};

static double rdist(const double *a, const double *b, size_t n)
{
    double s = 0;
    for (size_t i = 0; i < n; i++)
        s += (a[i] - b[i]) * (a[i] - b[i]);
    return sqrt(s);
}

static int confirm_in(struct doctor_ctx *c, const struct plant_params *p,
                      const struct screened *s, const bool *accepted,
                      const struct screened *all, int nall, const double *wcur,
                      const double *rcur, struct cbuf *B, struct confirm *cf,
                      struct hb_err *e)
{
    const struct doctor_opts *o = &c->o;
    memset(cf, 0, sizeof *cf);
    memcpy(cf->k, s->k, (size_t)s->nk * sizeof cf->k[0]);
    cf->nk = s->nk;
    int eff = s->k[0].eff, ch = chan_of(eff);
    struct doctor_evidence *ev = &cf->ev;
    ev->k = s->k[0].np;
    ev->n_samples = (double)c->nres;
    ev->lookalike = -1;
    ev->lookalike_share = NAN;
    ev->split = NAN;
    ev->eq_share = NAN;
    ev->z_holdout[0] = s->hb.z;
    ev->share_holdout[0] = s->hb.share;
    ev->z_holdout[1] = ev->share_holdout[1] = NAN;
    int rc;
    struct hb_err fe = {{0}};
    /* The other half: fitted on half B from half A's fit, tested on half A. */
    memcpy(cf->ko, s->k, (size_t)s->nk * sizeof cf->ko[0]);
    if ((rc = fit_set(c, cf->ko, s->nk, p, DOC_SEL_B, ch, HALF_ITERS, &cf->po, NULL, &fe)) <
            0 ||
        (rc = replay_w(c, &cf->po, ch, B->wh, B->ro)) < 0)
        goto failed;
    cf->have_b = true;
    struct wstats h;
    wstats_of(c, wcur, B->wh, DOC_SEL_A, ch, &h);
    ev->z_holdout[1] = h.z;
    ev->share_holdout[1] = h.share;
    if (!(h.share >= o->min_share && h.z >= o->min_z_holdout)) {
        snprintf(ev->verdict, sizeof ev->verdict,
                 "held-out (fit on half B, tested on half A): removes %.1f %% (z %.2f); "
                 "at least %.0f %% and z %.1f needed",
                 100 * h.share, h.z, 100 * o->min_share, o->min_z_holdout);
        return 0;
    }
    if ((rc = replay_w(c, &s->p, ch, NULL, B->re)) < 0)
        goto failed;
    (void)accepted;
    /* The null: the refit set alone (or the current model). A fit or replay that fails
     * rejects the candidate; only running out of memory is an error of the run. */
    size_t nr = c->nres;
    if (cf->nk > 1) {
        struct doctor_cand nk[DOC_FIT_MAXB];
        memcpy(nk, cf->k + 1, (size_t)(cf->nk - 1) * sizeof nk[0]);
        struct plant_params pnull;
        if ((rc = fit_set(c, nk, cf->nk - 1, p, DOC_SEL_ALL, ch, FIT_ITERS, &pnull, NULL,
                          &fe)) < 0 ||
            (rc = replay_w(c, &pnull, ch, B->wnull, B->rnull)) < 0)
            goto failed;
    } else {
        /* the current model's residuals, weighted as this candidate's fits are */
        memcpy(B->wnull, wcur, 2 * c->nw * sizeof *B->wnull);
        for (size_t w = 0; w < c->nw; w++)
            for (size_t i = c->w[w].off; i < c->w[w].off + (c->w[w].k1 - c->w[w].k0); i++)
                B->rnull[i] = rcur[i] * s->wf[w];
    }
    /* The joint fit on all windows, from half A's values. */
    if ((rc = fit_set(c, cf->k, cf->nk, p, DOC_SEL_ALL, ch, FIT_ITERS, &cf->p, cf->se, &fe)) <
            0 ||
        (rc = replay_w(c, &cf->p, ch, B->wj, B->rj)) < 0)
        goto failed;
    struct wstats w;
    wstats_of(c, B->wnull, B->wj, DOC_SEL_ALL, ch, &w);
    ev->dchi2 = w.dchi2;
    ev->dbic = w.dchi2 - ev->k * log(ev->n_samples);
    ev->share = w.share;
    ev->z_windows = w.z;
    ev->frac_better = w.frac;
    ev->eq_share = ch == DOC_CH_M ? eq_share_of(c, &cf->p) : NAN;
    double own = rdist(B->rnull, B->rj, nr);
    ev->split = own > 0 ? rdist(B->re, B->ro, nr) / own : INFINITY;
    /* Look-alikes: their held-out shares in the screening. */
    int la[4], nla = doctor_lookalikes(eff, la);
    double best_la = -INFINITY;
    for (int i = 0; i < nla; i++)
        for (int j = 0; j < nall; j++)
            if (all[j].ok && all[j].k[0].eff == la[i] && all[j].hb.share > best_la)
                best_la = all[j].hb.share, ev->lookalike = la[i];
    if (ev->lookalike >= 0)
        ev->lookalike_share = best_la;
    /* Clearly better than the look-alike: a margin of the share, or, where both explain
     * nearly everything, a clearly smaller remainder (at most 2/3 of the look-alike's).
     * Or, by parsimony, with fewer parameters and not clearly worse: on an axis with
     * Coulomb friction alone an offset force and a Coulomb asymmetry are the same
     * dynamics, and the one-parameter offset is the simpler account. */
    bool better = s->hb.share - best_la >= o->lookalike_margin ||
                  (1 - s->hb.share) * 1.5 <= (1 - best_la);
    bool worse = ev->lookalike >= 0 && (best_la - s->hb.share >= o->lookalike_margin ||
                                        (1 - best_la) * 1.5 <= (1 - s->hb.share));
    int la_np = -1;
    for (int j = 0; j < nall; j++)
        if (all[j].ok && all[j].k[0].eff == ev->lookalike)
            la_np = all[j].k[0].np;
    bool simpler = la_np > s->k[0].np && !worse;
    bool la_ok = ev->lookalike < 0 || better || simpler;
    bool dbic_ok = ev->dbic >= o->min_dbic, share_ok = ev->share >= o->min_share;
    bool z_ok = ev->z_windows >= o->min_z, split_ok = ev->split <= o->max_split;
    bool eq_ok = isnan(ev->eq_share) || ev->eq_share >= o->min_eq_share;
    ev->accepted = dbic_ok && share_ok && eq_ok && z_ok && split_ok && la_ok;
    if (ev->accepted)
        snprintf(ev->verdict, sizeof ev->verdict,
                 "accepted: removes %.1f %% of the %s channel's output error (held out "
                 "%.1f %% / %.1f %%)",
                 100 * ev->share, ch == DOC_CH_M ? "motor" : "table",
                 100 * ev->share_holdout[0], 100 * ev->share_holdout[1]);
    else if (!dbic_ok)
        snprintf(ev->verdict, sizeof ev->verdict, "joint refit: dBIC %.3g below %.0f", ev->dbic,
                 o->min_dbic);
    else if (!share_ok)
        snprintf(ev->verdict, sizeof ev->verdict,
                 "joint refit: removes %.1f %% of the channel's output error, below %.0f %%",
                 100 * ev->share, 100 * o->min_share);
    else if (!eq_ok)
        snprintf(ev->verdict, sizeof ev->verdict,
                 "joint refit: contradicted by the force balance of eq. 1 in steady sliding "
                 "(removes %.1f %% of its equation error, below %.0f %%)",
                 100 * ev->eq_share, 100 * o->min_eq_share);
    else if (!z_ok)
        snprintf(ev->verdict, sizeof ev->verdict, "joint refit: window z %.2f below %.1f",
                 ev->z_windows, o->min_z);
    else if (!split_ok)
        snprintf(ev->verdict, sizeof ev->verdict,
                 "halves disagree: their replays differ by %.2f of the effect's own change, "
                 "above %.2f",
                 ev->split, o->max_split);
    else
        snprintf(ev->verdict, sizeof ev->verdict,
                 "not clearly better than its look-alike %s (held-out share %.1f %% vs "
                 "%.1f %%: neither %.0f %% more nor 2/3 of its remainder, nor simpler)",
                 doctor_effect_name(ev->lookalike), 100 * s->hb.share, 100 * best_la,
                 100 * o->lookalike_margin);
    return 0;
failed:
    if (rc == -ENOMEM)
        return hb_err_set(e, rc, "out of memory in the joint refit of %s",
                           doctor_effect_name(eff));
    ev->accepted = false;
    snprintf(ev->verdict, sizeof ev->verdict, "refit failed: %.300s",
             fe.msg[0] ? fe.msg : replay_why(c, rc));
    return 0;
}

/* Confirms s with its fit weights installed. */
static int confirm_one(struct doctor_ctx *c, const struct plant_params *p,
                       const struct screened *s, const bool *accepted,
                       const struct screened *all, int nall, const double *wcur,
                       const double *rcur, struct cbuf *B, struct confirm *cf,
                       struct hb_err *e)
{
    int ch = chan_of(s->k[0].eff);
    use_weights(c, ch, s->wf);
    int rc = confirm_in(c, p, s, accepted, all, nall, wcur, rcur, B, cf, e);
    use_weights(c, ch, NULL);
    return rc;
}

static int cmp_screen(const void *a, const void *b)
{
    const struct screened *x = a, *y = b;
    if (x->pass != y->pass)
        return x->pass ? -1 : 1;
    if (x->ok != y->ok)
        return x->ok ? -1 : 1;
    /* a candidate not fitted (the pre-filters) ranks below every fitted one */
    double sx = x->ok && !isnan(x->hb.share) ? x->hb.share : -INFINITY;
    double sy = y->ok && !isnan(y->hb.share) ? y->hb.share : -INFINITY;
    return sx > sy ? -1 : sx < sy;
}

/* ---------------------------------------------------------------------------------- */
/* What is left                                                                       */
/* ---------------------------------------------------------------------------------- */

static int motor_var(int i)
{
    static const int v[] = {DOCTOR_VAR_F_VELOCITY, DOCTOR_VAR_F_ACCEL, DOCTOR_VAR_F_DIRECTION,
                            DOCTOR_VAR_F_POSITION, DOCTOR_VAR_F_ANGLE};
    return v[i];
}

static int table_var(int i)
{
    static const int v[] = {DOCTOR_VAR_T_VELOCITY,     DOCTOR_VAR_T_FORCE,
                            DOCTOR_VAR_T_DIRECTION,    DOCTOR_VAR_T_POSITION,
                            DOCTOR_VAR_T_POS_MOD_LEAD, DOCTOR_VAR_T_REVERSAL,
                            DOCTOR_VAR_T_ANGLE};
    return v[i];
}

static void unexplained(const struct doctor_ctx *c, struct doctor_result *r,
                        const double *wfin, const struct doctor_candidate *last, int nlast)
{
    for (int chn = 0; chn < 2; chn++) {
        struct doctor_unexplained *u = &r->unexplained[chn];
        memset(u, 0, sizeof *u);
        u->best_effect = -1;
        if (chn == DOCTOR_CH_TABLE && !c->has_table)
            continue;
        double g = chn ? r->gap_after.table_um : r->gap_after.motor_um;
        double g0 = chn ? r->gap_before.table_um : r->gap_before.motor_um;
        double sig = (chn ? c->sig_t : c->sig_m) * 1e6;
        u->gap_um = g;
        u->share_of_base = g0 > 0 ? (g * g) / (g0 * g0) : 0;
        /* Twice the channel's resolution: what is left at the floor is the noise
         * estimate's own uncertainty, not a disagreement. */
        u->present = g > 2 * sqrt(0.02) * sig;
        /* where: the channel's variables by eta^2 */
        int nv = chn ? 7 : 5;
        for (int i = 0; i < 3; i++)
            u->var[i] = -1;
        for (int i = 0; i < nv; i++) {
            int v = chn ? table_var(i) : motor_var(i);
            double x = r->analysis_after.eta2[v];
            for (int j = 0; j < 3; j++)
                if (u->var[j] < 0 || x > u->eta2[j]) {
                    for (int m = 2; m > j; m--)
                        u->var[m] = u->var[m - 1], u->eta2[m] = u->eta2[m - 1];
                    u->var[j] = v, u->eta2[j] = x;
                    break;
                }
        }
        /* the windows with the largest systematic residual */
        for (int j = 0; j < 3; j++)
            u->rms_um[j] = -1;
        for (size_t w = 0; w < c->nw; w++) {
            double len = (double)(c->w[w].k1 - c->w[w].k0);
            double x = sqrt(fmax(0, wfin[chn * c->nw + w] / len - 1)) * sig;
            for (int j = 0; j < 3; j++)
                if (x > u->rms_um[j]) {
                    for (int m = 2; m > j; m--)
                        u->rms_um[m] = u->rms_um[m - 1], u->t_from_s[m] = u->t_from_s[m - 1],
                        u->t_to_s[m] = u->t_to_s[m - 1];
                    u->rms_um[j] = x;
                    u->t_from_s[j] = c->d->t0_s + (double)c->w[w].k0 * c->d->dt_s;
                    u->t_to_s[j] = c->d->t0_s + (double)c->w[w].k1 * c->d->dt_s;
                    break;
                }
        }
        for (int i = 0; i < nlast; i++)
            if ((int)doctor_effect_channel(last[i].effect) == chn &&
                !isnan(last[i].share_holdout) &&
                (u->best_effect < 0 || last[i].share_holdout > u->best_share))
                u->best_effect = last[i].effect, u->best_share = last[i].share_holdout;
    }
}

/* ---------------------------------------------------------------------------------- */
/* The step loop                                                                      */
/* ---------------------------------------------------------------------------------- */

/* What the steps of doctor_run share: the context, the analysis's signals, the work
 * buffers, and what carries over from one step to the next. */
struct steps {
    struct doctor_ctx c;
    struct doctor_signals sg;
    double *wcur, *wtmp; /* the current model's chi^2 per window (2 * nw), and scratch */
    double *rcur[2];     /* its residuals, motor and table channel (nres each) */
    struct cbuf B;
    struct screened *sc;    /* the step's candidates, ranked (DOCTOR_N_EFFECTS) */
    struct screened *cache; /* the screening of each effect, while its channel's model is
                               unchanged (cached) */
    bool cached[DOCTOR_N_EFFECTS];
    bool accepted[DOCTOR_N_EFFECTS];
    struct confirm *cf, *best_cf; /* the candidate in confirmation; the step's */
    /* the replay of the candidate about to be the step (trace_model) */
    struct doctor_trace step_trace;
    struct doctor_gap step_gap;
    struct doctor_analysis a_cur; /* where the current model's residuals come from */
};

/* What the confirmation of one step came to. */
struct tally {
    int best;  /* the candidate that is the step; -1: none */
    int ncf;   /* candidates confirmed */
    int ngrew; /* of them, those that passed every test and would grow the gap */
};

/* The options, and a base model that the plant accepts, as the replay runs it, and
 * whose stroke holds the record's start. Returns 0, or negative errno with the
 * message. */
static int check_inputs(const struct doctor_data *d, const struct plant_params *base,
                        const struct doctor_opts *o, struct hb_err *e)
{
    if (!(o->window_s > 0) || o->max_steps < 0 || o->max_steps > DOCTOR_MAX_STEPS)
        return hb_err_set(e, -EINVAL,
                           "options: window_s %g must be > 0, max_steps %d in 0..%d",
                           o->window_s, o->max_steps, DOCTOR_MAX_STEPS);
    struct plant_params pb = *base;
    doctor_replay_params(&pb);
    struct plant *probe = malloc(sizeof *probe);
    if (!probe)
        return hb_err_set(e, -ENOMEM, "out of memory");
    double sub = (o->plant_hz > 0 ? o->plant_hz : doctor_plant_hz_auto(d->dt_s)) * d->dt_s;
    double hz = (sub < 1 ? 1 : round(sub)) / d->dt_s;
    int rc = plant_init(probe, &pb, 1.0 / hz, e);
    free(probe);
    if (rc < 0)
        return hb_err_prefix(e, rc, "base parameters");
    if (!(d->x_motor_m[0] >= 0 && d->x_motor_m[0] <= base->stroke_m))
        return hb_err_set(e, -EINVAL,
                           "%s: the motor starts at %g m, outside the model's stroke 0 .. %g m "
                           "(stroke_m): positions must be in the model's coordinates",
                           d->source, d->x_motor_m[0], base->stroke_m);
    return 0;
}

/* What can tell models apart: the windows in which the motor moves
 * (r->n_windows_moving), and how many the window tests need to name an effect
 * (r->min_windows_moving). Returns 0, or -EINVAL with the message when none moves. */
static int count_moving(const struct doctor_ctx *c, const struct doctor_opts *o,
                        struct doctor_result *r, struct hb_err *e)
{
    const struct doctor_data *d = c->d;
    double vmax = 0, xlo = INFINITY, xhi = -INFINITY;
    for (size_t k = 0; k < d->n; k++) {
        vmax = fmax(vmax, fabs(c->v[k]));
        xlo = fmin(xlo, d->x_motor_m[k]), xhi = fmax(xhi, d->x_motor_m[k]);
    }
    for (size_t w = 0; w < c->nw; w++) {
        bool moves = c->w[w].moving;
        for (size_t k = c->w[w].k0; k <= c->w[w].k1 && !moves; k++)
            moves = fabs(c->v[k]) >= MOVING_MPS;
        r->n_windows_moving += moves;
    }
    r->min_windows_moving = (size_t)ceil(o->min_z * o->min_z);
    if (r->n_windows_moving == 0)
        return hb_err_set(e, -EINVAL,
                           "%s: the record does not excite the model: the motor moves in none "
                           "of its %zu windows (at most %.3g mm/s, never %g mm/s; it spans "
                           "%.3g um in all); a window at rest stays at rest under every "
                           "candidate, so nothing can be told apart, and nothing is "
                           "diagnosed: give a record with motion",
                           d->source, c->nw, 1e3 * vmax, 1e3 * MOVING_MPS, 1e6 * (xhi - xlo));
    return 0;
}

/* The result's account of the record and the base before any step: the replay's rate,
 * the windows and sensors, the noise, and what the gap is resolved down to. */
static void describe_record(struct doctor_result *r, const struct doctor_ctx *c,
                            const struct plant_params *base, const struct doctor_opts *o)
{
    const struct doctor_data *d = c->d;
    r->base = *base;
    r->model = *base;
    r->plant_hz = (double)c->sub / d->dt_s;
    r->window_s = o->window_s;
    r->n_windows = c->nw;
    r->n_motor = c->nres;
    r->n_table = c->has_table ? c->nres : 0;
    r->one_sensor = !c->has_table;
    snprintf(r->one_sensor_why, sizeof r->one_sensor_why, "%s",
             c->has_table ? "" : d->one_sensor);
    r->dt_s = d->dt_s;
    r->jitter_max = d->jitter_max;
    r->aliasing = (struct doctor_aliasing){c->alias, c->alias_decided, c->alias_lead,
                                           c->alias_se, c->alias_spans};
    r->noise_motor_um = c->sig_m * 1e6;
    r->noise_table_um = c->has_table ? c->sig_t * 1e6 : 0;
    r->gap_floor_um =
        c->has_table ? sqrt(0.02 * 0.5 * (c->sig_m * c->sig_m + c->sig_t * c->sig_t)) * 1e6
                     : sqrt(0.02) * c->sig_m * 1e6;
    r->n = d->n;
}

/* The work buffers of the steps, and the analysis's signals, which r keeps (and
 * doctor_result_free frees). Returns 0, or -ENOMEM with the message. */
static int steps_alloc(struct steps *S, const struct plant_params *base,
                       struct doctor_result *r, struct hb_err *e)
{
    struct doctor_ctx *c = &S->c;
    size_t nw = c->nw, nr = c->nres;
    c->wfit = malloc(2 * nw * sizeof *c->wfit);
    c->wcap = malloc(2 * nw * sizeof *c->wcap);
    c->eq0 = malloc((c->nb + 1) * sizeof *c->eq0);
    c->eqw = malloc((c->nb + 1) * sizeof *c->eqw);
    c->eqt = malloc((c->nb + 1) * sizeof *c->eqt);
    S->wcur = malloc(2 * nw * sizeof *S->wcur);
    S->wtmp = malloc(2 * nw * sizeof *S->wtmp);
    S->rcur[0] = malloc(nr * sizeof(double));
    S->rcur[1] = malloc(nr * sizeof(double));
    S->B = (struct cbuf){malloc(2 * nw * sizeof(double)), malloc(2 * nw * sizeof(double)),
                         malloc(2 * nw * sizeof(double)), malloc(nr * sizeof(double)),
                         malloc(nr * sizeof(double)),     malloc(nr * sizeof(double)),
                         malloc(nr * sizeof(double))};
    S->sc = calloc(DOCTOR_N_EFFECTS, sizeof *S->sc);
    S->cache = calloc(DOCTOR_N_EFFECTS, sizeof *S->cache);
    S->cf = calloc(1, sizeof *S->cf);
    S->best_cf = calloc(1, sizeof *S->best_cf);
    const struct doctor_signals *sg = &S->sg;
    int src = doctor_signals_make(c, base, &S->sg);
    r->t_s = sg->t, r->v_mps = sg->v, r->a_mps2 = sg->a, r->f_drive_n = sg->f,
    r->angle_rad = sg->angle;
    r->pos_mod_lead_m = sg->modlead, r->travel_m = sg->travel, r->x_m = sg->x;
    const struct cbuf *B = &S->B;
    if (!c->wfit || !c->wcap || !c->eq0 || !c->eqw || !c->eqt || !S->wcur || !S->wtmp ||
        !S->rcur[0] || !S->rcur[1] || !B->wnull || !B->wj || !B->wh || !B->rnull || !B->rj ||
        !B->re || !B->ro || !S->sc || !S->cache || !S->cf || !S->best_cf || src < 0)
        return hb_err_set(e, -ENOMEM, "out of memory");
    return 0;
}

/* Frees what steps_alloc and doctor_ctx_init allocated, and the step's replay that did
 * not become one. */
static void steps_free(struct steps *S)
{
    free_trace(&S->step_trace);
    free(S->wcur);
    free(S->wtmp);
    free(S->rcur[0]);
    free(S->rcur[1]);
    struct cbuf *B = &S->B;
    free(B->wnull), free(B->wj), free(B->wh), free(B->rnull), free(B->rj), free(B->re),
        free(B->ro);
    free(S->sc);
    for (int i = 0; S->cache && i < DOCTOR_N_EFFECTS; i++)
        free(S->cache[i].wf);
    free(S->cache);
    free(S->cf);
    free(S->best_cf);
    doctor_ctx_free(&S->c);
}

/* The current model p at the start of step `step` (from 0): its chi^2 per window and
 * residuals (S->wcur, S->rcur), the scores' caps and the equation-error weights, every
 * fit weight 1. Returns 0, or negative errno with the message. */
static int step_setup(struct steps *S, const struct plant_params *p, int step,
                      struct hb_err *e)
{
    struct doctor_ctx *c = &S->c;
    for (size_t w = 0; w < 2 * c->nw; w++)
        c->wfit[w] = 1, c->wcap[w] = INFINITY;
    int rc;
    if ((rc = replay_w(c, p, DOC_CH_M, S->wcur, S->rcur[0])) < 0 ||
        (c->has_table && (rc = replay_w(c, p, DOC_CH_T, S->wcur, S->rcur[1])) < 0) ||
        (rc = set_caps(c, S->wcur)) < 0)
        return hb_err_set(e, rc, "the replay of the model of step %d failed: %s", step + 1,
                           replay_why(c, rc));
    eq_set(c, p);
    return 0;
}

/* 1. Screening on model p: every effect not accepted yet, into S->sc ranked by
 * cmp_screen. A channel's results carry over from the last step when the accepted
 * effect did not change that channel's model. Returns how many, or negative errno with
 * the message. */
static int screen_all(struct steps *S, const struct plant_params *p, struct hb_err *e)
{
    int ns = 0;
    for (int eff = 0; eff < DOCTOR_N_EFFECTS; eff++) {
        if (S->accepted[eff])
            continue;
        if (!S->cached[eff]) {
            int rc = screen_one(&S->c, p, eff, S->accepted, S->wcur, S->wtmp, &S->cache[eff],
                                e);
            if (rc < 0)
                return rc;
            S->cached[eff] = true;
        }
        if (S->cache[eff].ok || S->cache[eff].why[0])
            S->sc[ns++] = S->cache[eff];
    }
    qsort(S->sc, (size_t)ns, sizeof *S->sc, cmp_screen);
    return ns;
}

/* The report's entry of screened candidate s on model p, before any confirmation. */
static void report_screened(struct doctor_candidate *dc, const struct screened *s,
                            const struct plant_params *p)
{
    *dc = (struct doctor_candidate){.effect = s->k[0].eff,
                                    .refit = s->k[0].refit,
                                    .dbic = s->ok ? s->dbic : NAN,
                                    .share_holdout = s->ok ? s->hb.share : NAN,
                                    .z_holdout = s->ok ? s->hb.z : NAN,
                                    .eq_share = s->eq_share,
                                    .gap_before_um = NAN,
                                    .gap_after_um = NAN};
    snprintf(dc->verdict, sizeof dc->verdict, "%s", s->why);
    if (s->ok)
        dc->nparams = doctor_cand_report(&s->k[0], p, &s->p, NULL, dc->params);
}

/* The last test of a candidate that passed every test of the evidence (S->cf, report
 * dc): the whole record replayed with it, unweighted, must shrink the gap from gap_cur.
 * The scores are Winsorised over windows, the gap is not, and a candidate that throws a
 * few windows far off can pass the one and grow the other. One that fails is rejected
 * (S->cf->ev); one that passes leaves its replay in S->step_trace. Returns 0, or
 * -ENOMEM with the message. */
static int gap_test(struct steps *S, struct doctor_candidate *dc, double gap_cur,
                    struct hb_err *e)
{
    struct confirm *cf = S->cf;
    free_trace(&S->step_trace);
    int rc = trace_model(&S->c, &cf->p, &S->step_trace, &S->step_gap);
    if (rc == -ENOMEM)
        return hb_err_set(e, rc, "out of memory");
    dc->gap_before_um = gap_cur;
    dc->gap_after_um = rc == 0 ? S->step_gap.total_um : NAN;
    if (rc < 0) {
        cf->ev.accepted = false;
        snprintf(cf->ev.verdict, sizeof cf->ev.verdict,
                 "rejected: its replay of the whole record failed: %.300s",
                 replay_why(&S->c, rc));
        free_trace(&S->step_trace);
    } else if (!(S->step_gap.total_um < gap_cur)) {
        cf->ev.accepted = false;
        dc->gap_grew = true;
        snprintf(cf->ev.verdict, sizeof cf->ev.verdict,
                 "rejected: the gap would grow from %.4g to %.4g um, although it "
                 "removes %.1f %% of the %s channel's output error in the "
                 "windowed score; a step must shrink the gap",
                 gap_cur, dc->gap_after_um, 100 * cf->ev.share,
                 chan_of(dc->effect) == DOC_CH_M ? "motor" : "table");
        free_trace(&S->step_trace);
    }
    return 0;
}

/* 2. Confirmation of the step's ns candidates on model p (S->sc, ranked), each reported
 * in r->cand[r->nscreens]: best held-out share first, every channel competing on the
 * same scale, at most CONFIRM of those that passed the screening. The first that passes
 * every test and shrinks the gap (gap_cur) is the step (t->best; S->best_cf its
 * confirmation). Returns 0, or negative errno with the message. */
static int confirm_all(struct steps *S, struct doctor_result *r, const struct plant_params *p,
                       int ns, double gap_cur, struct tally *t, struct hb_err *e)
{
    struct screened *sc = S->sc;
    struct confirm *cf = S->cf;
    struct doctor_candidate *dc = r->cand[r->nscreens];
    *t = (struct tally){.best = -1};
    for (int i = 0; i < ns; i++) {
        report_screened(&dc[i], &sc[i], p);
        if (t->best >= 0 || !sc[i].pass)
            continue;
        if (t->ncf == CONFIRM) {
            snprintf(dc[i].verdict, sizeof dc[i].verdict,
                     "not confirmed: passed the screening, but only the best %d are",
                     CONFIRM);
            continue;
        }
        const double *rcur = S->rcur[chan_of(sc[i].k[0].eff) == DOC_CH_T];
        int rc = confirm_one(&S->c, p, &sc[i], S->accepted, sc, ns, S->wcur, rcur, &S->B, cf,
                             e);
        if (rc < 0)
            return rc;
        t->ncf++;
        dc[i].confirmed = true;
        if (cf->have_b)
            dc[i].nparams_b = doctor_cand_report(&cf->ko[0], p, &cf->po, NULL, dc[i].params_b);
        if (cf->ev.accepted && (rc = gap_test(S, &dc[i], gap_cur, e)) < 0)
            return rc;
        t->ngrew += dc[i].gap_grew;
        dc[i].ev = cf->ev;
        snprintf(dc[i].verdict, sizeof dc[i].verdict, "%s", cf->ev.verdict);
        if (cf->ev.accepted) {
            t->best = i;
            *S->best_cf = *cf;
        }
    }
    for (int i = t->best + 1; t->best >= 0 && i < ns; i++)
        if (sc[i].pass)
            snprintf(dc[i].verdict, sizeof dc[i].verdict,
                     "not confirmed: %s, with the larger held-out share, was accepted",
                     doctor_effect_name(sc[t->best].k[0].eff));
    return 0;
}

/* 3. Accepts the step (S->best_cf, its replay of the whole record S->step_trace): the
 * model, the step's report with the signature's eta^2 before and after, and the
 * screenings its change of the model makes stale dropped from the cache. */
static void accept_step(struct steps *S, struct doctor_result *r)
{
    const struct plant_params *p = &r->model; /* the model before the step */
    struct confirm *a = S->best_cf;
    struct doctor_step *st = &r->steps[r->nsteps];
    st->effect = a->k[0].eff;
    st->refit = a->k[0].refit;
    st->ev = a->ev;
    st->nparams = doctor_cand_report(&a->k[0], p, &a->p, a->se, st->params);
    size_t off = (size_t)a->k[0].np;
    for (int i = 1; i < a->nk && st->nrefit < DOCTOR_MAX_PARAMS - 4; i++) {
        st->nrefit += doctor_cand_report(&a->k[i], p, &a->p, a->se + off,
                                         st->refit_params + st->nrefit);
        off += (size_t)a->k[i].np;
    }
    S->accepted[st->effect] = true;
    /* What the joint refit changed: its channel's model; and cogging's ripple winds the
     * screw too (eq. 9's load), so the table channel's. */
    for (int x = 0; x < DOCTOR_N_EFFECTS; x++)
        if (chan_of(x) == chan_of(st->effect) ||
            (st->effect == DOCTOR_COGGING && chan_of(x) == DOC_CH_T))
            S->cached[x] = false;
    r->model = a->p;
    r->nsteps++;
    struct doctor_trace *t = &r->traces[r->nsteps];
    *t = S->step_trace;
    st->gap_after = S->step_gap;
    memset(&S->step_trace, 0, sizeof S->step_trace);
    struct doctor_analysis a_new;
    doctor_analyse(&S->c, &S->sg, t->r_table_m, t->f_res_n, &a_new);
    st->signature = doctor_signature(st->effect);
    st->eta2_before = S->a_cur.eta2[st->signature];
    st->eta2_after = a_new.eta2[st->signature];
    S->a_cur = a_new;
}

/* One step (from 0) on r->model: screening, confirmation, and the accepted candidate
 * added to the model. Returns 0 for a step, 1 when none was found (r->stop_reason says
 * why), or negative errno with the message. */
static int step_one(struct steps *S, struct doctor_result *r, int step, struct hb_err *e)
{
    const struct plant_params *p = &r->model;
    int rc = step_setup(S, p, step, e);
    if (rc < 0)
        return rc;
    int ns = screen_all(S, p, e);
    if (ns < 0)
        return ns;
    r->ncand[r->nscreens] = ns;
    double gap_cur =
        r->nsteps ? r->steps[r->nsteps - 1].gap_after.total_um : r->gap_before.total_um;
    struct tally t;
    if ((rc = confirm_all(S, r, p, ns, gap_cur, &t, e)) < 0)
        return rc;
    r->nscreens++;
    if (t.best < 0) {
        snprintf(r->stop_reason, sizeof r->stop_reason, "%s",
                 t.ncf == 0     ? "no candidate passed the screening (held-out share, "
                                  "window z, dBIC)"
                 : t.ngrew == 0 ? "no candidate passed every test of the evidence"
                                : "the candidates that passed every test of the evidence "
                                  "would grow the gap (rejected)");
        return 1;
    }
    accept_step(S, r);
    return 0;
}

/* The base model's replay and analysis, the steps up to o->max_steps, and what is left
 * unexplained. Returns 0, or negative errno with the message. */
static int run_steps(struct steps *S, struct doctor_result *r, const struct doctor_opts *o,
                     struct hb_err *e)
{
    struct doctor_ctx *c = &S->c;
    int rc;
    if ((rc = trace_model(c, &r->model, &r->traces[0], &r->gap_before)) < 0)
        return hb_err_set(e, rc, "the replay of the base model failed: %s",
                           replay_why(c, rc));
    doctor_analyse(c, &S->sg, r->traces[0].r_table_m, r->traces[0].f_res_n,
                   &r->analysis_before);
    S->a_cur = r->analysis_before;
    snprintf(r->stop_reason, sizeof r->stop_reason, "step limit (%d) reached", o->max_steps);
    for (int step = 0; step < o->max_steps && rc == 0; step++)
        rc = step_one(S, r, step, e);
    if (rc < 0)
        return rc;
    r->gap_after = r->nsteps ? r->steps[r->nsteps - 1].gap_after : r->gap_before;
    r->analysis_after = S->a_cur;
    if ((rc = replay_w(c, &r->model, DOC_CH_BOTH, S->wcur, NULL)) < 0)
        return hb_err_set(e, rc, "the replay of the final model failed: %s",
                           replay_why(c, rc));
    int ls = r->nscreens - 1;
    unexplained(c, r, S->wcur, ls >= 0 ? r->cand[ls] : NULL, ls >= 0 ? r->ncand[ls] : 0);
    return 0;
}

int doctor_run(const struct doctor_data *d, const struct plant_params *base,
               const struct doctor_opts *o, struct doctor_result *r, struct hb_err *e)
{
    double t_start = clock_s(CLOCK_MONOTONIC), cpu_start = clock_s(CLOCK_PROCESS_CPUTIME_ID);
    memset(r, 0, sizeof *r);
    int rc = check_inputs(d, base, o, e);
    if (rc < 0)
        return rc;
    struct steps S;
    memset(&S, 0, sizeof S);
    if ((rc = doctor_ctx_init(&S.c, d, o, base, e)) < 0)
        return rc;
    if ((rc = count_moving(&S.c, o, r, e)) < 0) {
        doctor_ctx_free(&S.c);
        return rc;
    }
    describe_record(r, &S.c, base, o);
    if ((rc = steps_alloc(&S, base, r, e)) == 0)
        rc = run_steps(&S, r, o, e);
    if (rc < 0)
        doctor_result_free(r);
    r->evaluations = S.c.evals;
    r->runtime_s = clock_s(CLOCK_MONOTONIC) - t_start;
    r->cpu_s = clock_s(CLOCK_PROCESS_CPUTIME_ID) - cpu_start;
    steps_free(&S);
    return rc;
}

void doctor_result_free(struct doctor_result *r)
{
    free(r->t_s);
    free(r->v_mps);
    free(r->a_mps2);
    free(r->f_drive_n);
    free(r->angle_rad);
    free(r->pos_mod_lead_m);
    free(r->travel_m);
    free(r->x_m);
    r->t_s = r->v_mps = r->a_mps2 = r->f_drive_n = r->angle_rad = r->pos_mod_lead_m =
        r->travel_m = r->x_m = NULL;
    for (int i = 0; i <= DOCTOR_MAX_STEPS; i++) {
        free(r->traces[i].r_motor_m);
        free(r->traces[i].r_table_m);
        free(r->traces[i].f_res_n);
        memset(&r->traces[i], 0, sizeof r->traces[i]);
    }
}
