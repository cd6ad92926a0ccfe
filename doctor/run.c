/* The step loop of hil doctor and the evidence that decides each step.
 *
 * Each step:
 * 1. Screening. Every effect of the vocabulary becomes a candidate on the current
 *    model (switched on, or refit when it is on already), gets initial values from a
 *    linear regression (screen.c) and is fitted alone by output error on its channel,
 *    on the even windows. Its score on all windows is dBIC = dchi2 - k ln N (chi^2 of
 *    the noise-normalised residuals).
 * 2. Confirmation of the best CONFIRM candidates: a joint refit with the effects
 *    accepted in earlier steps (of the same channel) and the base effects it is
 *    confounded with (backlash and scale delay with the compliance), against the same
 *    refit without it (the null). The evidence: dBIC; a paired z over the windows of
 *    the per-window improvement (windows are independent blocks of data; the samples
 *    within one are not); fits on the even windows tested on the odd ones and vice
 *    versa (held-out z), and the two halves' parameters agreeing (split); and a
 *    screening dBIC ahead of each look-alike's by a margin.
 * 3. The confirmed candidate with the largest dBIC is accepted; with none, the loop
 *    ends: nothing significant is left.
 */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "doctor/priv.h"

#define CONFIRM 3
#define SCREEN_ITERS 12
#define FIT_ITERS 30
#define HALF_ITERS 15

void doctor_opts_default(struct doctor_opts *o)
{
    *o = (struct doctor_opts){.plant_hz = 80000,
                              .window_s = 0.1,
                              .max_steps = 4,
                              .threads = 2,
                              .min_dbic = 10,
                              .min_z = 4,
                              .min_z_holdout = 2.8,
                              .max_split = 0.3,
                              .lookalike_margin = 10};
}

static double clock_s(clockid_t id)
{
    struct timespec t;
    clock_gettime(id, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* chi^2 per window and channel of model p (wchi2: 2 * nw), and optionally the raw
 * residuals. */
static int stats(struct doctor_ctx *c, const struct plant_params *p, int sel, int ch,
                 double *wchi2, double *raw_m, double *raw_t)
{
    return doctor_replay(c, p, sel, ch, NULL, wchi2, raw_m, raw_t);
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

static int chan_of(int eff)
{
    return doctor_effect_channel(eff) == DOCTOR_CH_TABLE ? DOC_CH_T : DOC_CH_M;
}

/* Paired statistics over the windows in sel and the channels in ch of the improvement
 * from model a to model b (per-window chi^2). *sum gets the total improvement. The z is
 * that of the relative improvement d_w = (a_w - b_w) / max(a_w, n_w) (n_w: the window's
 * residual samples, the chi^2 noise alone gives): bounded by 1, so that a few windows
 * with most of the signal (the reversals) do not swamp the test's variance, and about 0
 * in a window where the change only fits noise. The windows are independent blocks of
 * data; the samples within one are not (the replay integrates). */
static void paired(const struct doctor_ctx *c, const double *a, const double *b, int sel,
                   int ch, double *sum, double *z, double *frac)
{
    double s = 0, sr = 0, sr2 = 0, nwin = 0, better = 0;
    int nch = ((ch & DOC_CH_M) != 0) + ((ch & DOC_CH_T) != 0);
    for (size_t w = 0; w < c->nw; w++) {
        if (!doctor_win_in(w, sel))
            continue;
        double d = 0, a0 = 0;
        if (ch & DOC_CH_M)
            d += a[w] - b[w], a0 += a[w];
        if (ch & DOC_CH_T)
            d += a[c->nw + w] - b[c->nw + w], a0 += a[c->nw + w];
        double len = (double)(c->w[w].k1 - c->w[w].k0) * nch;
        double rel = d / fmax(a0, len);
        s += d, sr += rel, sr2 += rel * rel, nwin++;
        better += d > 0;
    }
    *sum = s;
    double mean = nwin ? sr / nwin : 0;
    double var = nwin > 1 ? (sr2 - nwin * mean * mean) / (nwin - 1) : 0;
    *z = var > 0 ? mean / sqrt(var / nwin) : (mean > 0 ? INFINITY : 0);
    if (frac)
        *frac = nwin ? better / nwin : 0;
}

struct screened {
    struct doctor_cand k;
    double dbic;
    bool ok;
};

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

/* ---------------------------------------------------------------------------------- */

struct confirm {
    struct doctor_cand k[DOC_FIT_MAXB]; /* [0] the candidate, then the refit set */
    int nk;
    int ch;
    struct plant_params p; /* the joint fit's model */
    double se[DOC_FIT_MAXB * DOC_CAND_MAXP];
    struct doctor_evidence ev;
};

static int fit_set(struct doctor_ctx *c, struct doctor_cand *ks, int nk,
                   const struct plant_params *p0, int sel, int ch, int iters,
                   struct plant_params *out, double *se, struct hil_err *e)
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

static double zdist(const struct doctor_cand *a, const struct doctor_cand *b)
{
    double s = 0;
    for (int i = 0; i < a->np; i++)
        s += (a->z[i] - b->z[i]) * (a->z[i] - b->z[i]);
    return sqrt(s);
}

static double zsize(const struct doctor_cand *a)
{
    double s = 0;
    for (int i = 0; i < a->np; i++)
        s += (a->z[i] - a->z0[i]) * (a->z[i] - a->z0[i]);
    return sqrt(s);
}

/* Joint refit and evidence for screened candidate s on model p. accepted: effects
 * added in earlier steps. */
static int confirm_one(struct doctor_ctx *c, const struct plant_params *p,
                       const struct screened *s, const bool *accepted,
                       const struct screened *all, int nall, const double *wchi2_cur,
                       struct confirm *cf, struct hil_err *e)
{
    const struct doctor_opts *o = &c->o;
    memset(cf, 0, sizeof *cf);
    cf->k[0] = s->k;
    cf->nk = 1;
    int eff = s->k.eff, ch = chan_of(eff);
    /* The refit set: accepted effects of the channel, and confounders. */
    int conf[4], nconf = doctor_confounders(eff, p, conf);
    for (int x = 0; x < DOCTOR_N_EFFECTS && cf->nk < DOC_FIT_MAXB; x++) {
        bool want = x != eff && accepted[x] && chan_of(x) == ch;
        for (int i = 0; i < nconf; i++)
            want = want || (conf[i] == x && x != eff);
        if (want && doctor_cand_setup(&cf->k[cf->nk], x, p, c) == 0)
            cf->nk++;
    }
    cf->ch = ch;
    size_t nw = c->nw;
    double *wnull = malloc(2 * nw * sizeof *wnull), *wj = malloc(2 * nw * sizeof *wj);
    double *wh = malloc(2 * nw * sizeof *wh);
    int rc = -ENOMEM;
    if (!wnull || !wj || !wh) {
        hil_err_set(e, rc, "out of memory");
        goto out;
    }
    /* The null: the refit set alone. A fit or replay that fails (GSL, or parameters
     * the plant rejects) rejects the candidate; only running out of memory is an error
     * of the run. */
    struct plant_params pnull = *p;
    struct hil_err fe = {{0}};
    if (cf->nk > 1) {
        struct doctor_cand nk[DOC_FIT_MAXB];
        memcpy(nk, cf->k + 1, (size_t)(cf->nk - 1) * sizeof nk[0]);
        if ((rc = fit_set(c, nk, cf->nk - 1, p, DOC_SEL_ALL, ch, FIT_ITERS, &pnull, NULL,
                          &fe)) < 0 ||
            (rc = stats(c, &pnull, DOC_SEL_ALL, ch, wnull, NULL, NULL)) < 0)
            goto failed;
    } else {
        memcpy(wnull, wchi2_cur, 2 * nw * sizeof *wnull);
    }
    /* The joint fit. */
    if ((rc = fit_set(c, cf->k, cf->nk, p, DOC_SEL_ALL, ch, FIT_ITERS, &cf->p, cf->se, &fe)) <
            0 ||
        (rc = stats(c, &cf->p, DOC_SEL_ALL, ch, wj, NULL, NULL)) < 0)
        goto failed;
    struct doctor_evidence *ev = &cf->ev;
    ev->k = s->k.np;
    ev->n_samples = (double)c->nres;
    paired(c, wnull, wj, DOC_SEL_ALL, ch, &ev->dchi2, &ev->z_windows, &ev->frac_better);
    ev->dbic = ev->dchi2 - ev->k * log(ev->n_samples);
    ev->z_holdout[0] = ev->z_holdout[1] = NAN;
    ev->split = NAN;
    ev->lookalike = -1;
    ev->lookalike_dbic = NAN;
    rc = 0;
    if (!(ev->dbic >= o->min_dbic && ev->z_windows >= o->min_z)) {
        snprintf(ev->verdict, sizeof ev->verdict,
                 ev->dbic < o->min_dbic ? "dBIC %.1f below %.0f" : "window z %.2f below %.1f",
                 ev->dbic < o->min_dbic ? ev->dbic : ev->z_windows,
                 ev->dbic < o->min_dbic ? o->min_dbic : o->min_z);
        goto out;
    }
    /* Split halves: fit on one, test on the other. */
    struct doctor_cand half[2][DOC_FIT_MAXB];
    for (int h = 0; h < 2; h++) {
        int fit_sel = h == 0 ? DOC_SEL_EVEN : DOC_SEL_ODD;
        int test_sel = h == 0 ? DOC_SEL_ODD : DOC_SEL_EVEN;
        memcpy(half[h], cf->k, (size_t)cf->nk * sizeof half[h][0]);
        struct plant_params ph;
        if ((rc = fit_set(c, half[h], cf->nk, p, fit_sel, ch, HALF_ITERS, &ph, NULL, &fe)) <
                0 ||
            (rc = stats(c, &ph, test_sel, ch, wh, NULL, NULL)) < 0)
            goto failed;
        double sum, frac;
        paired(c, wnull, wh, test_sel, ch, &sum, &ev->z_holdout[h], &frac);
    }
    double size = zsize(&cf->k[0]);
    ev->split = size > 0 ? zdist(&half[0][0], &half[1][0]) / size : INFINITY;
    /* Look-alikes: their screening scores. */
    int la[4], nla = doctor_lookalikes(eff, la);
    double best_la = -INFINITY;
    for (int i = 0; i < nla; i++)
        for (int j = 0; j < nall; j++)
            if (all[j].ok && all[j].k.eff == la[i] && all[j].dbic > best_la)
                best_la = all[j].dbic, ev->lookalike = la[i];
    if (ev->lookalike >= 0)
        ev->lookalike_dbic = best_la;
    bool la_ok = ev->lookalike < 0 || s->dbic - best_la >= o->lookalike_margin;
    bool hold_ok = ev->z_holdout[0] >= o->min_z_holdout && ev->z_holdout[1] >= o->min_z_holdout;
    bool split_ok = ev->split <= o->max_split;
    ev->accepted = hold_ok && split_ok && la_ok;
    if (ev->accepted)
        snprintf(ev->verdict, sizeof ev->verdict, "accepted");
    else if (!hold_ok)
        snprintf(ev->verdict, sizeof ev->verdict, "held-out z %.2f / %.2f below %.1f",
                 ev->z_holdout[0], ev->z_holdout[1], o->min_z_holdout);
    else if (!split_ok)
        snprintf(ev->verdict, sizeof ev->verdict, "halves disagree: split %.2f above %.2f",
                 ev->split, o->max_split);
    else
        snprintf(ev->verdict, sizeof ev->verdict,
                 "not clearly better than its look-alike %s (screening dBIC %.1f vs %.1f)",
                 doctor_effect_name(ev->lookalike), s->dbic, best_la);
    goto out;
failed:
    if (rc == -ENOMEM) {
        hil_err_set(e, rc, "out of memory in the joint refit of %s", doctor_effect_name(eff));
        goto out;
    }
    cf->ev.accepted = false;
    cf->ev.lookalike = -1;
    snprintf(cf->ev.verdict, sizeof cf->ev.verdict, "joint refit failed: %.120s",
             fe.msg[0] ? fe.msg : "the plant rejected the parameters");
    rc = 0;
out:
    free(wnull);
    free(wj);
    free(wh);
    return rc;
}

static int cmp_screen(const void *a, const void *b)
{
    const struct screened *x = a, *y = b;
    if (x->ok != y->ok)
        return x->ok ? -1 : 1;
    return x->dbic > y->dbic ? -1 : x->dbic < y->dbic;
}

static int analyse_model(struct doctor_ctx *c, const struct plant_params *p,
                         const struct doctor_signals *sg, const struct doctor_trace *t,
                         struct doctor_analysis *a)
{
    (void)p;
    doctor_analyse(c, sg, t->r_table_m, t->f_res_n, a);
    return 0;
}

int doctor_run(const struct doctor_data *d, const struct plant_params *base,
               const struct doctor_opts *o, struct doctor_result *r, struct hil_err *e)
{
    double t_start = clock_s(CLOCK_MONOTONIC), cpu_start = clock_s(CLOCK_PROCESS_CPUTIME_ID);
    memset(r, 0, sizeof *r);
    if (!(o->window_s > 0) || o->max_steps < 0 || o->max_steps > DOCTOR_MAX_STEPS)
        return hil_err_set(e, -EINVAL,
                           "options: window_s %g must be > 0, max_steps %d in 0..%d",
                           o->window_s, o->max_steps, DOCTOR_MAX_STEPS);
    /* The base must be a model the plant accepts, as the replay runs it. */
    struct plant_params pb = *base;
    doctor_replay_params(&pb);
    {
        struct plant *probe = malloc(sizeof *probe);
        if (!probe)
            return hil_err_set(e, -ENOMEM, "out of memory");
        int rc = plant_init(probe, &pb, 1.0 / o->plant_hz, e);
        free(probe);
        if (rc < 0)
            return hil_err_prefix(e, rc, "base parameters");
    }
    if (!(d->x_motor_m[0] >= 0 && d->x_motor_m[0] <= base->stroke_m))
        return hil_err_set(e, -EINVAL,
                           "%s: the motor starts at %g m, outside the model's stroke 0 .. %g m "
                           "(stroke_m): positions must be in the model's coordinates",
                           d->source, d->x_motor_m[0], base->stroke_m);
    struct doctor_ctx c;
    int rc = doctor_ctx_init(&c, d, o, base, e);
    if (rc < 0)
        return rc;
    r->base = *base;
    r->model = *base;
    r->plant_hz = o->plant_hz;
    r->window_s = o->window_s;
    r->n_windows = c.nw;
    r->n_motor = r->n_table = c.nres;
    r->noise_motor_um = c.sig_m * 1e6;
    r->noise_table_um = c.sig_t * 1e6;
    r->gap_floor_um = sqrt(0.02 * 0.5 * (c.sig_m * c.sig_m + c.sig_t * c.sig_t)) * 1e6;
    r->n = d->n;
    struct doctor_signals sg;
    size_t nw = c.nw;
    double *wcur = malloc(2 * nw * sizeof *wcur), *wtmp = malloc(2 * nw * sizeof *wtmp);
    struct screened *sc = calloc(DOCTOR_N_EFFECTS, sizeof *sc);
    struct screened *cache = calloc(DOCTOR_N_EFFECTS, sizeof *cache);
    struct confirm *cf = calloc(CONFIRM, sizeof *cf);
    int src = doctor_signals_make(&c, base, &sg);
    r->t_s = sg.t, r->v_mps = sg.v, r->a_mps2 = sg.a, r->f_drive_n = sg.f,
    r->angle_rad = sg.angle;
    r->pos_mod_lead_m = sg.modlead, r->travel_m = sg.travel, r->x_m = sg.x;
    if (!wcur || !wtmp || !sc || !cache || !cf || src < 0) {
        rc = hil_err_set(e, -ENOMEM, "out of memory");
        goto out;
    }
    if ((rc = trace_model(&c, &r->model, &r->traces[0], &r->gap_before)) < 0) {
        hil_err_set(e, rc, "replay of the base model failed");
        goto out;
    }
    analyse_model(&c, &r->model, &sg, &r->traces[0], &r->analysis_before);
    struct doctor_analysis a_cur = r->analysis_before;
    bool accepted[DOCTOR_N_EFFECTS] = {false};
    /* the screening of each effect, while its channel's model is unchanged */
    bool cached[DOCTOR_N_EFFECTS] = {false};
    snprintf(r->stop_reason, sizeof r->stop_reason, "step limit (%d) reached", o->max_steps);
    for (int step = 0; step < o->max_steps; step++) {
        struct plant_params *p = &r->model;
        if ((rc = stats(&c, p, DOC_SEL_ALL, DOC_CH_BOTH, wcur, NULL, NULL)) < 0) {
            hil_err_set(e, rc, "replay failed");
            goto out;
        }
        double chi_cur[2] = {0, 0};
        for (size_t w = 0; w < nw; w++)
            chi_cur[0] += wcur[w], chi_cur[1] += wcur[nw + w];
        /* 1. Screening. A channel's results carry over from the last step when the
         * accepted effect did not change that channel's model. Each candidate is fitted
         * on the even windows (half the cost) and scored on all. */
        int ns = 0;
        for (int eff = 0; eff < DOCTOR_N_EFFECTS; eff++) {
            if (accepted[eff])
                continue;
            struct screened *s = &cache[eff];
            if (!cached[eff]) {
                memset(s, 0, sizeof *s);
                cached[eff] = true;
                if (doctor_cand_setup(&s->k, eff, p, &c) < 0)
                    continue;
                if ((rc = doctor_screen_init(&c, p, &s->k)) < 0) {
                    hil_err_set(e, rc, "screening %s", doctor_effect_name(eff));
                    goto out;
                }
                struct plant_params pf;
                int ch = chan_of(eff);
                struct hil_err fe;
                if (fit_set(&c, &s->k, 1, p, DOC_SEL_EVEN, ch, SCREEN_ITERS, &pf, NULL, &fe) <
                        0 ||
                    stats(&c, &pf, DOC_SEL_ALL, ch, wtmp, NULL, NULL) < 0)
                    continue;
                double chi = 0;
                for (size_t w = 0; w < nw; w++)
                    chi += ch == DOC_CH_M ? wtmp[w] : wtmp[nw + w];
                double cur = ch == DOC_CH_M ? chi_cur[0] : chi_cur[1];
                s->dbic = (cur - chi) - s->k.np * log((double)c.nres);
                s->ok = true;
            }
            if (s->ok)
                sc[ns++] = *s;
        }
        qsort(sc, (size_t)ns, sizeof *sc, cmp_screen);
        /* 2. Confirmation. */
        int best = -1;
        int ncf = 0;
        for (int i = 0; i < ns && ncf < CONFIRM; i++) {
            if (!sc[i].ok || sc[i].dbic < o->min_dbic)
                break;
            if ((rc = confirm_one(&c, p, &sc[i], accepted, sc, ns, wcur, &cf[ncf], e)) < 0)
                goto out;
            if (cf[ncf].ev.accepted && (best < 0 || cf[ncf].ev.dbic > cf[best].ev.dbic))
                best = ncf;
            ncf++;
        }
        /* The screening table of this step. */
        r->ncand_last = 0;
        for (int i = 0; i < ns; i++) {
            struct doctor_candidate *dc = &r->cand_last[r->ncand_last++];
            dc->effect = sc[i].k.eff;
            dc->refit = sc[i].k.refit;
            dc->dbic = sc[i].dbic;
            dc->confirmed = i < ncf;
            if (i < ncf)
                dc->ev = cf[i].ev;
        }
        if (best < 0) {
            snprintf(r->stop_reason, sizeof r->stop_reason, "%s",
                     ncf == 0 ? "no candidate improves the model significantly (screening dBIC "
                                "below the threshold)"
                              : "no candidate passed every test of the evidence");
            break;
        }
        /* 3. Accept. */
        struct confirm *a = &cf[best];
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
        accepted[st->effect] = true;
        /* What the joint refit changed: its channel's model; and cogging's ripple winds the
         * screw too (eq. 9's load), so the table channel's. */
        for (int x = 0; x < DOCTOR_N_EFFECTS; x++)
            if (chan_of(x) == chan_of(st->effect) ||
                (st->effect == DOCTOR_COGGING && chan_of(x) == DOC_CH_T))
                cached[x] = false;
        r->model = a->p;
        r->nsteps++;
        struct doctor_trace *t = &r->traces[r->nsteps];
        if ((rc = trace_model(&c, &r->model, t, &st->gap_after)) < 0) {
            hil_err_set(e, rc, "replay failed");
            goto out;
        }
        struct doctor_analysis a_new;
        analyse_model(&c, &r->model, &sg, t, &a_new);
        st->signature = doctor_signature(st->effect);
        st->eta2_before = a_cur.eta2[st->signature];
        st->eta2_after = a_new.eta2[st->signature];
        a_cur = a_new;
    }
    r->gap_after = r->nsteps ? r->steps[r->nsteps - 1].gap_after : r->gap_before;
    r->analysis_after = a_cur;
    rc = 0;
out:
    if (rc < 0) {
        doctor_result_free(r);
    }
    r->evaluations = c.evals;
    r->runtime_s = clock_s(CLOCK_MONOTONIC) - t_start;
    r->cpu_s = clock_s(CLOCK_PROCESS_CPUTIME_ID) - cpu_start;
    free(wcur);
    free(wtmp);
    free(sc);
    free(cache);
    free(cf);
    doctor_ctx_free(&c);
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
