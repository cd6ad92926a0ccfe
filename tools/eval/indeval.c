/* indeval: the independent simulator's matrix of make doctor-eval (indeval.h). */
#include "tools/eval/indeval.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "doctor/doctor.h"
#include "plant/plant.h"
#include "tools/eval/indsim.h"

/* ---------------------------------------------------------------------------------- */
/* The matrix                                                                         */
/* ---------------------------------------------------------------------------------- */

enum vkind { V_LUGRE_PID, V_TANH_PID, V_SWITCH_PPI, V_LUGRE_WIDE, V_LUGRE_1KHZ, V_N };

static const char *const vname[V_N] = {
    "LuGre friction, PID, sine", "tanh friction, PID, sine", "Karnopp friction, P-PI, sine",
    "LuGre friction, PID, trapezoid over 100 mm",
    "LuGre friction, PID, sine at 1 kHz, one sensor, jittered timestamps"};

static void variation(struct indsim_opts *o, int v, double duration_s, int seed)
{
    *o = indsim_defaults();
    o->duration_s = duration_s;
    o->seed = (uint64_t)(1000 * v + seed);
    switch (v) {
    case V_TANH_PID:
        o->friction = INDSIM_FRICTION_TANH;
        break;
    case V_SWITCH_PPI:
        o->friction = INDSIM_FRICTION_SWITCH;
        o->controller = INDSIM_CTRL_PPI;
        break;
    case V_LUGRE_WIDE:
        /* reciprocating moves over 100 mm: the compliance's shape along the screw */
        o->profile = INDSIM_PROFILE_TRAPEZOID;
        o->distance_m = 0.1;
        o->speeds_mps[0] = 0.005, o->speeds_mps[1] = 0.02, o->speeds_mps[2] = 0.05;
        o->nspeeds = 3;
        break;
    case V_LUGRE_1KHZ:
        o->rate_hz = 1000;
        o->sensors = INDSIM_ONE_NONE;
        o->jitter_ns = 30;
        break;
    default:
        break;
    }
}

/* A case: what the truth adds to params/paper.ini, the base, and what must be named. */
struct icase {
    char name[40];
    int effect;      /* named first (-1: nothing: clean) */
    bool refit;      /* ... as a refit */
    int effect2;     /* named as well, any order (-1: none) */
    char base[120];  /* params file */
    char sets[6][48]; /* "key=value", bare params keys */
    int nsets;
    bool table;      /* needs the linear scale */
};

#define BASE "tools/eval/base/"

static void new_case(struct icase *c, const char *name, int eff)
{
    memset(c, 0, sizeof *c);
    snprintf(c->name, sizeof c->name, "%s", name);
    c->effect = eff;
    c->effect2 = -1;
    snprintf(c->base, sizeof c->base, "params/paper.ini");
}

static int cases_of(int v, int seed, struct icase *c)
{
    int n = 0;
    bool scale = v != V_LUGRE_1KHZ;
#define NEW(nm, eff) new_case(&c[n], nm, eff)
#define SET(s) snprintf(c[n].sets[c[n].nsets++], sizeof c[n].sets[0], "%s", (s))
    NEW("clean", -1);
    n++;
    /* [effects] of params/paper.ini, at its magnitudes */
    NEW("backlash", DOCTOR_BACKLASH), SET("backlash=on"), SET("backlash_m=5e-6");
    c[n++].table = true;
    NEW("feedback_delay", DOCTOR_FEEDBACK_DELAY), SET("feedback_delay=on"),
        SET("scale_delay_s=0.0025");
    c[n++].table = true;
    NEW("lead_error", DOCTOR_LEAD_ERROR), SET("lead_error=on"), SET("lead_error_m=2e-6");
    snprintf(c[n].sets[c[n].nsets++], sizeof c[n].sets[0], "lead_error_phase_rad=%g",
             0.7 * seed);
    c[n++].table = true;
    NEW("cogging", DOCTOR_COGGING), SET("cogging=on"), SET("cogging_n=2"),
        SET("cogging_per_rev=6");
    snprintf(c[n].sets[c[n].nsets++], sizeof c[n].sets[0], "cogging_phase_rad=%g", 0.4 * seed);
    n++;
    NEW("offset_force", DOCTOR_OFFSET_FORCE), SET("offset_force=on"),
        SET("offset_force_n=10");
    n++;
    /* the truth is the paper's model; the base lacks one term */
    static const struct {
        const char *name, *file;
        int eff;
        bool table;
    } missing[] = {{"viscous", "no-viscous.ini", DOCTOR_VISCOUS, false},
                   {"coulomb", "no-coulomb.ini", DOCTOR_COULOMB, false},
                   {"stribeck", "no-stribeck.ini", DOCTOR_STRIBECK, false},
                   {"friction_asymmetry", "no-asymmetry.ini", DOCTOR_FRICTION_ASYMMETRY, false},
                   {"compliance", "no-compliance.ini", DOCTOR_COMPLIANCE, true}};
    for (size_t i = 0; i < sizeof missing / sizeof missing[0]; i++) {
        NEW(missing[i].name, missing[i].eff);
        snprintf(c[n].base, sizeof c[n].base, BASE "%s", missing[i].file);
        c[n++].table = missing[i].table;
    }
    NEW("mass", DOCTOR_MASS), c[n].refit = true;
    SET(seed % 2 ? "mass_kg=90" : "mass_kg=60");
    n++;
    /* a base wrong in one parameter: refit */
    NEW("coulomb-30%-low", DOCTOR_COULOMB), c[n].refit = true;
    snprintf(c[n].base, sizeof c[n].base, BASE "coulomb-low.ini");
    n++;
    NEW("mass-wrong", DOCTOR_MASS), c[n].refit = true;
    snprintf(c[n].base, sizeof c[n].base, BASE "mass-90.ini");
    n++;
    if (v == V_LUGRE_WIDE) {
        NEW("compliance-sign", DOCTOR_COMPLIANCE), c[n].refit = true;
        snprintf(c[n].base, sizeof c[n].base, BASE "compliance-c1-flipped.ini");
        c[n++].table = true;
    }
    /* a wrong base and a hidden effect */
    NEW("coulomb-low+backlash", DOCTOR_COULOMB), c[n].refit = true;
    c[n].effect2 = DOCTOR_BACKLASH;
    snprintf(c[n].base, sizeof c[n].base, BASE "coulomb-low.ini");
    SET("backlash=on"), SET("backlash_m=5e-6");
    c[n++].table = true;
#undef NEW
#undef SET
    /* one sensor: no table effects */
    int m = 0;
    for (int i = 0; i < n; i++)
        if (scale || !c[i].table)
            c[m++] = c[i];
    return m;
}

/* ---------------------------------------------------------------------------------- */
/* Running a case                                                                     */
/* ---------------------------------------------------------------------------------- */

struct indeval_result {
    int variation; /* -1: the EMPS stand-in */
    int seed;
    struct icase c;
    bool ok_run;
    char err[200];
    int nsteps;
    int eff[DOCTOR_MAX_STEPS];
    bool refit[DOCTOR_MAX_STEPS];
    double gap_before, gap_after, ref_gap; /* ref: the clean twin's (EMPS: the truth's) */
    bool first_ok, named_ok, gap_ok;
    char pdesc[300];
    double runtime_s, cpu_s;
    double table_before, table_after; /* for the compliance refit */
};

static int load_and_run(const char *csv, const char *base, int max_steps,
                        struct doctor_result *r, struct hb_err *e)
{
    struct plant_params b;
    struct doctor_data d;
    if (plant_params_load(&b, base, e) < 0 || doctor_data_load_csv(&d, csv, e) < 0)
        return -1;
    struct doctor_opts o;
    doctor_opts_default(&o);
    o.max_steps = max_steps;
    int rc = doctor_run(&d, &b, &o, r, e);
    doctor_data_free(&d);
    return rc;
}

static void describe(struct indeval_result *x, const struct doctor_result *r,
                     const struct plant_params *truth)
{
    size_t m = 0;
    x->pdesc[0] = 0;
    for (int i = 0; i < r->nsteps; i++) {
        const struct doctor_step *s = &r->steps[i];
        for (int j = 0; j < s->nparams && j < 4; j++) {
            const char *k = s->params[j].key;
            double t = NAN;
#define T(key)                                                                                 \
    if (!strcmp(k, #key))                                                                      \
        t = truth->key;
            T(backlash_m) T(scale_delay_s) T(cogging_n) T(cogging_phase_rad) T(lead_error_m)
            T(offset_force_n) T(muv_pos_nspm) T(muv_neg_nspm) T(fc_pos_n) T(fc_neg_n)
            T(fs_pos_n) T(fs_neg_n) T(vs_pos_mps) T(vs_neg_mps) T(mass_kg) T(c1_per_n)
            T(c2_m_per_n)
#undef T
            m += (size_t)snprintf(x->pdesc + m, m < sizeof x->pdesc ? sizeof x->pdesc - m : 0,
                                  "%s%s %.4g (%.4g)", m ? "; " : "", k, s->params[j].value, t);
        }
    }
}

static void run_one(const struct indeval_opts *o, int v, int seed, const struct icase *c,
                    double ref_gap, struct indeval_result *x)
{
    memset(x, 0, sizeof *x);
    x->variation = v, x->seed = seed, x->c = *c, x->ref_gap = ref_gap;
    struct indsim_opts io;
    variation(&io, v, o->duration_s, seed);
    for (int i = 0; i < c->nsets; i++)
        io.sets[io.nsets++] = x->c.sets[i]; /* x->c lives as long as the run */
    char csv[600], tpath[600];
    snprintf(csv, sizeof csv, "%s/ind-%d-%d-%s.csv", o->work, v, seed, c->name);
    snprintf(tpath, sizeof tpath, "%s/ind-%d-%d-%s.truth.ini", o->work, v, seed, c->name);
    struct hb_err e = {0};
    struct indsim_truth t;
    struct plant_params truth;
    struct doctor_result r;
    if (indsim_run(&io, csv, &e) < 0 || indsim_truth_resolve(&io, &t, &e) < 0 ||
        indsim_truth_write(&t, tpath, NULL, &e) < 0 ||
        plant_params_load(&truth, tpath, &e) < 0 ||
        load_and_run(csv, c->base, DOCTOR_MAX_STEPS > 4 ? 4 : DOCTOR_MAX_STEPS, &r, &e) < 0) {
        snprintf(x->err, sizeof x->err, "%.190s", e.msg);
        remove(csv), remove(tpath);
        return;
    }
    remove(csv), remove(tpath);
    x->ok_run = true;
    x->nsteps = r.nsteps;
    for (int i = 0; i < r.nsteps; i++)
        x->eff[i] = r.steps[i].effect, x->refit[i] = r.steps[i].refit;
    x->gap_before = r.gap_before.total_um;
    x->gap_after = r.gap_after.total_um;
    x->table_before = r.gap_before.table_um;
    x->table_after = r.gap_after.table_um;
    x->runtime_s = r.runtime_s, x->cpu_s = r.cpu_s;
    if (c->effect < 0) {
        x->first_ok = x->named_ok = r.nsteps == 0;
    } else {
        x->first_ok = r.nsteps > 0 && r.steps[0].effect == c->effect &&
                      (!c->refit || r.steps[0].refit);
        bool have1 = false, have2 = c->effect2 < 0;
        for (int i = 0; i < r.nsteps; i++) {
            have1 = have1 || r.steps[i].effect == c->effect;
            have2 = have2 || r.steps[i].effect == c->effect2;
        }
        x->named_ok = have1 && have2;
        /* with a second effect, either may come first */
        if (c->effect2 >= 0)
            x->first_ok = x->named_ok && (r.steps[0].effect == c->effect ||
                                          r.steps[0].effect == c->effect2);
    }
    x->gap_ok = isfinite(ref_gap) && x->gap_after <= 1.25 * ref_gap;
    describe(x, &r, &truth);
    int ls = r.nscreens - 1;
    if (c->effect < 0 && r.nsteps == 0 && ls >= 0 && r.ncand[ls] > 0) {
        const struct doctor_candidate *b = &r.cand[ls][0];
        snprintf(x->pdesc, sizeof x->pdesc, "best remaining: %s (%s), held-out share %.3g %%: %.150s",
                 doctor_effect_name(b->effect), b->refit ? "refit" : "add",
                 100 * b->share_holdout, b->verdict);
    }
    doctor_result_free(&r);
}

/* The EMPS stand-in: 1 kHz, one sensor, a PD loop; the base has neither friction nor
 * offset; the truth's own gap is the published model's. */
static void run_emps(const struct indeval_opts *o, int seed, double asym,
                     struct indeval_result *x)
{
    memset(x, 0, sizeof *x);
    x->variation = -1, x->seed = seed;
    snprintf(x->c.name, sizeof x->c.name, asym ? "emps-fc-asymmetric" : "emps");
    x->c.effect = x->c.effect2 = -1;
    struct indsim_opts io = indsim_defaults();
    struct hb_err e = {0};
    char csv[600], tpath[600], bpath[600];
    snprintf(csv, sizeof csv, "%s/emps-%d.csv", o->work, seed);
    snprintf(tpath, sizeof tpath, "%s/emps-%d.truth.ini", o->work, seed);
    snprintf(bpath, sizeof bpath, "%s/emps-%d.base.ini", o->work, seed);
    struct indsim_truth t;
    struct doctor_result r, rt;
    if (indsim_preset(&io, "emps", &e) < 0)
        goto fail;
    io.seed = (uint64_t)(500 + seed);
    io.emps_fc_asym = asym;
    if (indsim_run(&io, csv, &e) < 0 || indsim_truth_resolve(&io, &t, &e) < 0 ||
        indsim_truth_write(&t, tpath, NULL, &e) < 0)
        goto fail;
    /* the base: no friction, no offset, and nothing of theirs left in the numbers */
    t.coulomb = t.stribeck = t.viscous = t.friction_asymmetry = t.offset_force = false;
    t.fc_pos_n = t.fs_pos_n = 0, t.fc_neg_n = t.fs_neg_n = 0;
    t.muv_pos_nspm = t.muv_neg_nspm = 0, t.offset_force_n = 0;
    if (indsim_truth_write(&t, bpath, NULL, &e) < 0)
        goto fail;
    struct plant_params truth;
    if (plant_params_load(&truth, tpath, &e) < 0 || load_and_run(csv, tpath, 0, &rt, &e) < 0)
        goto fail;
    x->ref_gap = rt.gap_before.total_um;
    doctor_result_free(&rt);
    if (load_and_run(csv, bpath, 4, &r, &e) < 0)
        goto fail;
    x->ok_run = true;
    x->nsteps = r.nsteps;
    bool v = false, c = false, off = false;
    for (int i = 0; i < r.nsteps; i++) {
        x->eff[i] = r.steps[i].effect, x->refit[i] = r.steps[i].refit;
        v = v || x->eff[i] == DOCTOR_VISCOUS;
        c = c || x->eff[i] == DOCTOR_COULOMB;
        off = off || x->eff[i] == DOCTOR_OFFSET_FORCE;
    }
    x->gap_before = r.gap_before.total_um, x->gap_after = r.gap_after.total_um;
    x->runtime_s = r.runtime_s, x->cpu_s = r.cpu_s;
    const struct plant_params *m = &r.model;
    double ev = fabs(m->muv_pos_nspm - truth.muv_pos_nspm) / truth.muv_pos_nspm;
    double ec = fabs(m->fc_pos_n - truth.fc_pos_n) / truth.fc_pos_n;
    x->named_ok = v && c && off;
    x->first_ok = x->named_ok && ev <= 0.1 && ec <= 0.1;
    x->gap_ok = x->gap_after <= x->ref_gap * (1 + 1e-9);
    snprintf(x->pdesc, sizeof x->pdesc,
             "viscous %.4g (%.4g), coulomb %.4g / %.4g (%.4g / %.4g), offset %.4g (%.4g)",
             m->muv_pos_nspm, truth.muv_pos_nspm, m->fc_pos_n, m->fc_neg_n, truth.fc_pos_n,
             truth.fc_neg_n, m->offset_force ? m->offset_force_n : 0, truth.offset_force_n);
    doctor_result_free(&r);
    remove(csv), remove(tpath), remove(bpath);
    return;
fail:
    snprintf(x->err, sizeof x->err, "%.190s", e.msg);
    remove(csv), remove(tpath), remove(bpath);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void steps_str(const struct indeval_result *x, char *b, size_t n)
{
    size_t m = 0;
    b[0] = 0;
    for (int i = 0; i < x->nsteps; i++)
        m += (size_t)snprintf(b + m, m < n ? n - m : 0, "%s%s%s", i ? ", " : "",
                              doctor_effect_name(x->eff[i]), x->refit[i] ? " (refit)" : "");
    if (!x->nsteps)
        snprintf(b, n, "(none)");
}

int indeval_run(struct indeval_opts *o, FILE *progress)
{
    double t0 = now_s();
    int nv = o->quick ? 1 : V_N;
    int cap = nv * o->seeds * 20 + 2 * o->seeds;
    o->res = calloc((size_t)cap, sizeof *o->res);
    if (!o->res)
        return -ENOMEM;
    o->nres = 0;
    for (int v = 0; v < nv; v++)
        for (int s = 1; s <= o->seeds; s++) {
            struct icase cs[20];
            int n = cases_of(v, s, cs);
            double ref = NAN;
            for (int i = 0; i < n; i++) {
                struct indeval_result *x = &o->res[o->nres++];
                run_one(o, v, s, &cs[i], ref, x);
                if (cs[i].effect < 0 && x->ok_run)
                    x->ref_gap = ref = x->gap_before; /* the clean twin comes first */
                char st[200];
                steps_str(x, st, sizeof st);
                fprintf(progress, "ind v%d s%d %-22s -> %-40s gap %.4g -> %.4g (clean %.4g) %5.1f s%s\n",
                        v, s, cs[i].name, x->ok_run ? st : x->err, x->gap_before, x->gap_after,
                        ref, x->runtime_s, x->first_ok && x->named_ok ? "" : "  WRONG");
                fflush(progress);
            }
        }
    for (int s = 1; s <= o->seeds; s++)
        for (int a = 0; a < 2; a++) {
            struct indeval_result *x = &o->res[o->nres++];
            run_emps(o, s, a ? 0.1 : 0, x);
            char st[200];
            steps_str(x, st, sizeof st);
            fprintf(progress, "emps s%d %-22s -> %-40s gap %.4g -> %.4g (truth %.4g) %5.1f s%s\n",
                    s, x->c.name, x->ok_run ? st : x->err, x->gap_before, x->gap_after,
                    x->ref_gap, x->runtime_s, x->first_ok && x->gap_ok ? "" : "  MISSED");
            fflush(progress);
        }
    o->wall_s = now_s() - t0;
    return 0;
}

/* ---------------------------------------------------------------------------------- */
/* The report                                                                         */
/* ---------------------------------------------------------------------------------- */

static const char *const abbr[DOCTOR_N_EFFECTS] = {"visc", "coul", "strib", "asym",
                                                   "mass", "comp", "back",  "delay",
                                                   "cog",  "lead", "offs"};

void indeval_report(const struct indeval_opts *o, FILE *f)
{
    int nv = o->quick ? 1 : V_N;
    /* totals */
    int n1 = 0, right = 0, ncl = 0, fp = 0, ngap = 0, gapok = 0, nref = 0, refok = 0;
    int nemps = 0, emps_ok = 0;
    double tmax10 = 0, tmax1 = 0, tmaxe = 0, cmax10 = 0;
    for (int i = 0; i < o->nres; i++) {
        const struct indeval_result *x = &o->res[i];
        if (x->variation < 0) {
            nemps++;
            emps_ok += x->first_ok && x->gap_ok;
            tmaxe = fmax(tmaxe, x->runtime_s);
            continue;
        }
        if (x->variation == V_LUGRE_1KHZ)
            tmax1 = fmax(tmax1, x->runtime_s);
        else
            tmax10 = fmax(tmax10, x->runtime_s), cmax10 = fmax(cmax10, x->cpu_s);
        if (x->c.effect < 0) {
            ncl++, fp += !(x->ok_run && x->nsteps == 0);
            continue;
        }
        if (x->c.refit || x->c.effect2 >= 0) {
            nref++, refok += x->first_ok && x->named_ok && x->gap_ok;
            continue;
        }
        n1++, right += x->first_ok;
        if (x->first_ok)
            ngap++, gapok += x->gap_ok;
    }
    fprintf(f, "### Summary against the targets\n\n");
    fprintf(f,
            "%d variations of the independent simulator x %d seed%s, each record %.0f s "
            "(10 kHz, or 1 kHz), and the EMPS stand-in; the whole matrix took %.0f s.\n\n",
            nv, o->seeds, o->seeds == 1 ? "" : "s", o->duration_s, o->wall_s);
    fprintf(f, "| target | result | met |\n|---|---|---|\n");
    fprintf(f,
            "| each effect at the magnitudes of params/paper.ini [effects]: the right effect "
            "named first in >= 95 %% | %d / %d = %.1f %% | %s |\n",
            right, n1, n1 ? 100.0 * right / n1 : 0, right >= 0.95 * n1 ? "yes" : "**no**");
    fprintf(f, "| nothing named on clean records | %d false positive%s of %d | %s |\n", fp,
            fp == 1 ? "" : "s", ncl, fp == 0 ? "yes" : "**no**");
    fprintf(f,
            "| after the step, the gap within 25 %% of the same record's without the hidden "
            "effect (the clean twin's) | %d / %d named cases | %s |\n",
            gapok, ngap, gapok == ngap ? "yes" : "**no**");
    fprintf(f,
            "| bases wrong in one parameter (and with a hidden effect): refit, named, gap "
            "within 25 %% | %d / %d | %s |\n",
            refok, nref, refok == nref ? "yes" : "**no**");
    fprintf(f,
            "| EMPS stand-in (1 kHz, one sensor): viscous, coulomb, offset_force named, "
            "viscous and coulomb within 10 %%, final gap <= the true model's | %d / %d | %s "
            "|\n",
            emps_ok, nemps, emps_ok == nemps ? "yes" : "**no**");
    fprintf(f,
            "| a %.0f s record at 10 kHz analysed in <= 30 s | longest %.1f s (CPU %.1f s) | %s "
            "|\n",
            o->duration_s, tmax10, cmax10, tmax10 <= 30 ? "yes" : "**no**");
    fprintf(f,
            "| a %.0f s record at 1 kHz analysed in <= 10 s | longest %.1f s (EMPS stand-in, "
            "25 s: %.1f s) | %s |\n\n",
            o->duration_s, tmax1, tmaxe, tmax1 <= 10 * o->duration_s / 25 && tmaxe <= 10
                                              ? "yes" : "**no**");
    /* confusion matrix per variation */
    for (int v = 0; v < nv; v++) {
        fprintf(f, "### Confusion matrix: %s\n\n| hidden \\ named first |", vname[v]);
        for (int j = 0; j < DOCTOR_N_EFFECTS; j++)
            fprintf(f, " %s |", abbr[j]);
        fprintf(f, " - |\n|---|");
        for (int j = 0; j <= DOCTOR_N_EFFECTS; j++)
            fprintf(f, "---|");
        fprintf(f, "\n");
        for (int i = 0; i <= DOCTOR_N_EFFECTS; i++) {
            int cnt[DOCTOR_N_EFFECTS + 1] = {0}, tot = 0;
            for (int k = 0; k < o->nres; k++) {
                const struct indeval_result *x = &o->res[k];
                if (x->variation != v || x->c.refit || x->c.effect2 >= 0)
                    continue;
                int want = i < DOCTOR_N_EFFECTS ? i : -1;
                if (x->c.effect != want)
                    continue;
                tot++;
                int fst = x->ok_run && x->nsteps ? x->eff[0] : -1;
                cnt[fst < 0 ? DOCTOR_N_EFFECTS : fst]++;
            }
            if (!tot)
                continue;
            fprintf(f, "| %s |", i < DOCTOR_N_EFFECTS ? doctor_effect_name(i) : "clean");
            for (int j = 0; j <= DOCTOR_N_EFFECTS; j++)
                fprintf(f, cnt[j] ? (j == i ? " **%d** |" : " %d |") : " |", cnt[j]);
            fprintf(f, "\n");
        }
        fprintf(f, "\n");
    }
    fprintf(f, "### Cases\n\nGap: the systematic RMS output error (um) before and after; "
               "clean: the clean twin's gap (for the EMPS stand-in: the true model's). "
               "Parameters: fitted (true).\n\n| variation | seed | case | named | gap "
               "before | gap after | clean | parameters | time (s) |\n|---|---|---|---|---|"
               "---|---|---|---|\n");
    for (int i = 0; i < o->nres; i++) {
        const struct indeval_result *x = &o->res[i];
        char st[200];
        steps_str(x, st, sizeof st);
        bool ok = x->variation < 0 ? x->first_ok && x->gap_ok
                                   : x->first_ok && x->named_ok && (x->c.effect < 0 || x->gap_ok);
        if (!x->ok_run)
            fprintf(f, "| %s | %d | %s | error: %s | | | | | |\n",
                    x->variation < 0 ? "EMPS stand-in" : vname[x->variation], x->seed,
                    x->c.name, x->err);
        else
            fprintf(f, "| %s | %d | %s | %s%s | %.4g | %.4g | %.4g | %s | %.1f |\n",
                    x->variation < 0 ? "EMPS stand-in" : vname[x->variation], x->seed,
                    x->c.name, st, ok ? "" : " **(missed)**", x->gap_before, x->gap_after,
                    x->ref_gap, x->pdesc[0] ? x->pdesc : "-", x->runtime_s);
    }
    fprintf(f, "\n");
}

void indeval_free(struct indeval_opts *o)
{
    free(o->res);
    o->res = NULL;
    o->nres = 0;
}
