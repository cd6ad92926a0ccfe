/* doctor's internals, shared by its files (not installed; doctor/doctor.h is the API).
 *
 * data.c     the measured data, its derived signals, windows, blocks, noise
 * effects.c  the vocabulary as parameterised changes of a struct plant_params
 * replay.c   the two replays (motor windows, table transmission) and their residuals
 * fit.c      GSL nonlinear least squares over a set of candidates
 * screen.c   initial values from linear regressions (equation error, table error)
 * analyse.c  where the residuals come from: binned dependence, cross-correlation
 * run.c      the step loop and the evidence
 * json.c     doctor.json
 */
#ifndef HIL_DOCTOR_PRIV_H
#define HIL_DOCTOR_PRIV_H

#include <stdbool.h>
#include <stddef.h>

#include "doctor/doctor.h"
#include "plant/plant.h"

#define DOC_MAX_THREADS 8
#define DOC_CAND_MAXP 6 /* internal parameters of one candidate */
#define DOC_FIT_MAXB 6  /* candidates in one joint fit */

/* A re-initialisation window of the motor replay: the simulation starts at sample k0
 * from the measured position and velocity v0 and is compared at samples k0+1 .. k1. */
struct doctor_win {
    size_t k0, k1;
    double v0;
    bool moving; /* false: starts at rest (v0 = 0 exactly, stuck) */
    bool half_b; /* in half B of the split-half tests (else half A): a fixed hash of
                    the index, not its parity, which a periodic excitation would alias
                    (a 1 s sine cut into 0.1 s windows puts every reversal of one
                    direction into the even windows) */
    size_t off;  /* offset of its residuals among all windows' (k1 - k0 each) */
};

/* A block of the equation-error balance of eq. 1: samples ka .. kb-1 sliding in one
 * direction; M (v(kb) - v(ka)) = sum dt (u - F(x, v)). */
struct doctor_block {
    size_t ka, kb;
    int dir; /* +1 or -1 */
};

/* The analysis context: data, derived signals, the partition, the noise. */
struct doctor_ctx {
    const struct doctor_data *d;
    struct doctor_opts o;
    int sub;         /* plant substeps per sample */
    double dt_plant; /* 1 / plant_hz */
    bool has_table;  /* the record has a linear scale: the table channel exists */
    /* The time spans of data.c in samples at the record's rate: the half-width of the
     * velocity fit, of a moving window start's one-direction test, and a block. */
    int sg_h, start_h, blk;
    double ku;       /* N per V (eq. 2) of the base */
    double lead_m;
    double *v;           /* motor velocity, Savitzky-Golay (quadratic, +-1 ms) */
    double *a;           /* motor acceleration, same fit */
    double *xmid, *vmid; /* midpoint position and velocity of frame k (k .. k+1) */
    size_t nw;
    struct doctor_win *w;
    size_t nres; /* residual samples per channel over all windows */
    size_t nb;
    struct doctor_block *b;
    double sig_m, sig_t; /* measurement noise of the motor and table readings [m] */
    /* The command-within-a-sample test (data.c, alias_check): the fraction of a command
     * change that acts before its row and its standard error (NaN: too few spans of
     * steady sliding), the spans used, whether the record resolves it well enough to
     * decide, and whether it says a controller faster than the record. */
    double alias_lead, alias_se;
    size_t alias_spans;
    bool alias_decided, alias;
    /* Robust window weights (run.c sets them): wcap[ch * nw + w] is a window's cap of
     * chi^2 in the scores; wfit[ch * nw + w] multiplies its residuals in the vectors
     * doctor_replay returns for the fits (not its per-window chi^2), 1: full weight. */
    double *wfit, *wcap;
    /* The equation-error test of run.c, per step: the current model's force residual
     * per block, its Winsorising weights, and scratch (nb each). */
    double *eq0, *eqw, *eqt;
    int evals;           /* replays run */
    /* The last replay that was not finite (doctor_replay's -ERANGE): the record's line
     * whose command drove it there, and the quantity. */
    char nonfinite[400];
};

/* A candidate: one effect switched on (add) or its parameters corrected (refit),
 * with internal parameters z in scaled SI units (value = z * unit, or as effects.c
 * documents for the effect). */
struct doctor_cand {
    int eff;
    bool refit;
    int np;
    double z[DOC_CAND_MAXP];
    double z0[DOC_CAND_MAXP]; /* the values that leave the model unchanged */
    double unit[DOC_CAND_MAXP];
    const char *name[DOC_CAND_MAXP]; /* what each z is, for messages */
    /* the setup's flags and discrete choices */
    bool asym;       /* the model has separate negative-direction friction */
    int per_rev;     /* cogging harmonics per revolution */
    double period_m; /* lead-error period */
    bool comp_shape; /* compliance: scale of the base's (c1, c2); else c2, c1 = 0 */
    bool comp_two;   /* compliance: c1 and c2 both (the data span the screw) */
    double c1_ref, c2_ref;
    unsigned fric_mask; /* friction_asymmetry: which negative-branch terms (1 fc, 2 ds+vs,
                           4 mu) */
};

/* ---- data.c ---- */
/* The replay's rate when none is asked for (doctor_opts.plant_hz = 0). */
double doctor_plant_hz_auto(double dt_s);
int doctor_ctx_init(struct doctor_ctx *c, const struct doctor_data *d,
                    const struct doctor_opts *o, const struct plant_params *base,
                    struct hb_err *e);
void doctor_ctx_free(struct doctor_ctx *c);

/* ---- effects.c ---- */
/* Sets up the candidate for effect eff on model p: add when the effect is off, refit
 * when it is on (mass: always refit). Returns 0, or -1 when the effect has nothing to
 * fit in p (e.g. friction_asymmetry with every friction term off). */
int doctor_cand_setup(struct doctor_cand *k, int eff, const struct plant_params *p,
                      const struct doctor_ctx *c);
/* Writes candidate k with internal parameters z into p (clamped to valid values). */
void doctor_cand_apply(const struct doctor_cand *k, const double *z, struct plant_params *p);
/* The effect's parameters as plant params keys and values, for the report. Returns the
 * count (<= DOCTOR_MAX_PARAMS). */
int doctor_cand_report(const struct doctor_cand *k, const struct plant_params *before,
                       const struct plant_params *after, const double *se_z,
                       struct doctor_param *out);
/* The look-alikes of an effect (docs/doctor.md section 6: compliance vs delay, backlash vs compliance,
 * friction asymmetry vs offset, lead error vs cogging). Returns the count. */
int doctor_lookalikes(int eff, int *out);
/* Effects refit jointly with eff because they are confounded with it, if on in p. */
int doctor_confounders(int eff, const struct plant_params *p, int *out);
/* The variable whose dependence gives the effect away. */
int doctor_signature(int eff);

/* ---- replay.c ---- */
enum { DOC_SEL_ALL = 0, DOC_SEL_A = 1, DOC_SEL_B = 2 };
enum { DOC_CH_M = 1, DOC_CH_T = 2, DOC_CH_BOTH = 3 };
static inline bool doctor_win_in(const struct doctor_ctx *c, size_t w, int sel)
{
    return sel == DOC_SEL_ALL || (sel == DOC_SEL_B) == c->w[w].half_b;
}
/* Residual samples per channel for a selection. */
size_t doctor_nres(const struct doctor_ctx *c, int sel);
/* Replays model p. For the channels in ch, writes the noise-normalised residuals of the
 * selected windows into r (motor first, then table; doctor_nres each), and the per-window
 * chi^2 into wchi2[2 * nw] (motor, table; may be NULL). raw_m / raw_t (n samples each,
 * may be NULL) get the unnormalised residuals per sample, NaN elsewhere. Returns 0,
 * -EINVAL when plant_init rejects p, or -ERANGE when the replay is not finite somewhere
 * (c->nonfinite names the line and the quantity; r then holds a large constant, wchi2
 * and raw_m / raw_t are not complete). */
int doctor_replay(struct doctor_ctx *c, const struct plant_params *p, int sel, int ch,
                  double *r, double *wchi2, double *raw_m, double *raw_t);
/* The model as the replay runs it: quantisation and end stops off. */
void doctor_replay_params(struct plant_params *p);

/* ---- fit.c ---- */
struct doctor_fit {
    int nb;
    struct doctor_cand *k[DOC_FIT_MAXB];
    struct plant_params p0; /* the model the candidates are applied to */
    int sel, ch;
    int maxiter;
    /* results */
    double chi2;
    double se[DOC_FIT_MAXB * DOC_CAND_MAXP]; /* standard errors of z */
    int iters;
    bool ok;
};
/* Fits the candidates' z jointly (starting from their current z, which it updates).
 * Returns 0 or a negative errno (GSL failure: message in e). */
int doctor_fit_run(struct doctor_ctx *c, struct doctor_fit *f, struct hb_err *e);
/* p0 with every candidate of f applied at its current z, in vocabulary order. */
void doctor_fit_params(const struct doctor_fit *f, struct plant_params *p);

/* ---- screen.c ---- */
/* Initial values for candidate k on model p, from linear regressions of the force
 * residual of eq. 1 (motor effects) or of the table output error (table effects; may
 * run replays). Updates k->z and the discrete choices. */
int doctor_screen_init(struct doctor_ctx *c, const struct plant_params *p,
                       struct doctor_cand *k);
/* For a candidate ks[0] and the effects refit with it (ks[1..nk-1], at their current
 * values): one joint linear regression of the force residual on the columns of the
 * set's linear motor effects (viscous, coulomb, offset_force, mass), so that the fit
 * starts where a term that stood in for the missing one gives its share back. Returns
 * 0 or -ENOMEM. */
int doctor_screen_init_set(struct doctor_ctx *c, const struct plant_params *p,
                           struct doctor_cand *ks, int nk);
/* The force residual of eq. 1 per block for model p [N]: the force the model is
 * missing, e = (u - F(x, v)) - M a over the block. out has c->nb entries. */
void doctor_force_residual(const struct doctor_ctx *c, const struct plant_params *p,
                           double *out);

/* ---- analyse.c ---- */
struct doctor_signals {
    double *t, *v, *a, *f, *angle, *modlead, *travel, *x;
};
int doctor_signals_make(const struct doctor_ctx *c, const struct plant_params *p,
                        struct doctor_signals *s);
void doctor_analyse(const struct doctor_ctx *c, const struct doctor_signals *s,
                    const double *r_table, const double *f_res_sample,
                    struct doctor_analysis *out);
double doctor_eta2(const double *x, const double *r, size_t n, int kind, double lo, double hi);

#endif
