/* doctor_eval: hil doctor's evaluation matrix (make doctor-eval).
 *
 * For every case of tools/eval/cases.c: generate the data with the bench itself
 * (docgen.h: ctrld closing the loop, sensor quantisation and noise), load it from its
 * CSV, run the doctor on the case's base model, and score what it named against the
 * truth. Writes docs/doctor.md: the template tools/eval/doctor.md.in (the method)
 * with its @RESULTS@ line replaced by the tables (confusion matrix, parameter recovery,
 * gaps, false positives on clean data, run times, the targets met or not).
 *
 *     build/bin/doctor_eval --out docs/doctor.md [--seeds 3] [--clean 20] [--work DIR]
 */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "doctor/doctor.h"
#include "plant/plant.h"
#include "tools/eval/cases.h"
#include "tools/eval/docgen.h"
#include "tools/eval/indeval.h"

/* What a case scores. */
struct outcome {
    struct doccase c;
    bool ok_run;
    char err[200];
    int nsteps;
    int eff[DOCTOR_MAX_STEPS];
    double gap_before, gap_after, floor;
    double ratio[DOCTOR_MAX_STEPS];  /* per step: gap before it / max(after, floor) */
    double cratio[DOCTOR_MAX_STEPS]; /* the same for the gap of the effect's channel */
    double perr;                     /* largest relative parameter error of the expected */
    double perr2;                    /* ... of the second effect (pairs) */
    char pdesc[400];                 /* the scored parameters: fitted vs true */
    bool params_ok;
    double runtime_s, cpu_s;
    double load1; /* the machine's 1-minute load average when the case ended */
    int replays;
    int first;  /* first named effect or -1 */
    bool named; /* the expected effect(s) named */
    int extra;  /* steps naming anything else */
};

/* The truth's value of a params key the doctor reports. */
static bool pget(const struct plant_params *p, const char *k, double *v)
{
#define K(name)                                                                                \
    if (!strcmp(k, #name)) {                                                                   \
        *v = (double)p->name;                                                                  \
        return true;                                                                           \
    }
    K(muv_pos_nspm)
    K(muv_neg_nspm)
    K(fc_pos_n)
    K(fc_neg_n) K(fs_pos_n) K(fs_neg_n) K(vs_pos_mps) K(vs_neg_mps) K(mass_kg) K(c1_per_n)
        K(c2_m_per_n) K(backlash_m) K(scale_delay_s) K(cogging_n) K(cogging_phase_rad)
            K(cogging_per_rev) K(lead_error_m) K(lead_error_phase_rad) K(lead_error_period_m)
                K(offset_force_n)
#undef K
                    return false;
}

/* The parameters scored for an effect, and how: relative error, or a phase's error in
 * radians (wrapped), or an integer that must be exact. */
enum { REL, PHASE, EXACT };
struct scored {
    const char *key;
    int how;
};

static int scored_of(int eff, struct scored *s)
{
    int n = 0;
#define S(k, h)                                                                                \
    s[n++] = (struct scored)                                                                   \
    {                                                                                          \
        k, h                                                                                   \
    }
    switch (eff) {
    case DOCTOR_VISCOUS:
        S("muv_pos_nspm", REL), S("muv_neg_nspm", REL);
        break;
    case DOCTOR_COULOMB:
        S("fc_pos_n", REL), S("fc_neg_n", REL);
        break;
    case DOCTOR_STRIBECK:
        S("fs_pos_n", REL), S("fs_neg_n", REL), S("vs_pos_mps", REL), S("vs_neg_mps", REL);
        break;
    case DOCTOR_FRICTION_ASYMMETRY:
        S("fc_neg_n", REL), S("fs_neg_n", REL), S("vs_neg_mps", REL), S("muv_neg_nspm", REL);
        break;
    case DOCTOR_MASS:
        S("mass_kg", REL);
        break;
    case DOCTOR_COMPLIANCE:
        S("c1_per_n", REL), S("c2_m_per_n", REL);
        break;
    case DOCTOR_BACKLASH:
        S("backlash_m", REL);
        break;
    case DOCTOR_FEEDBACK_DELAY:
        S("scale_delay_s", REL);
        break;
    case DOCTOR_COGGING:
        S("cogging_n", REL), S("cogging_phase_rad", PHASE), S("cogging_per_rev", EXACT);
        break;
    case DOCTOR_LEAD_ERROR:
        S("lead_error_m", REL), S("lead_error_phase_rad", PHASE),
            S("lead_error_period_m", EXACT);
        break;
    case DOCTOR_OFFSET_FORCE:
        S("offset_force_n", REL);
        break;
    }
#undef S
    return n;
}

/* Scores effect eff's parameters in the final model against the truth. The target:
 * relative errors <= 10 %, phases within 0.1 rad, integers exact. Returns the largest
 * relative error (phases count as error / 1 rad, integers as 0 or 1). */
static double score_params(int eff, const struct plant_params *model,
                           const struct plant_params *truth, const struct plant_params *base,
                           char *desc, size_t dl, bool *ok)
{
    struct scored s[8];
    int n = scored_of(eff, s);
    double worst = 0;
    size_t m = strlen(desc);
    for (int i = 0; i < n; i++) {
        double v, t;
        if (!pget(model, s[i].key, &v) || !pget(truth, s[i].key, &t))
            continue;
        double err;
        if (s[i].how == PHASE) {
            err = fabs(remainder(v - t, 2 * M_PI));
            *ok = *ok && err <= 0.1;
        } else if (s[i].how == EXACT) {
            err = fabs(v - t) > 1e-9 * fabs(t) ? 1 : 0;
            *ok = *ok && err == 0;
        } else {
            err = fabs(v - t) / fabs(t);
            *ok = *ok && err <= 0.10;
        }
        worst = fmax(worst, err);
        m += (size_t)snprintf(desc + m, m < dl ? dl - m : 0, "%s%s %.4g (%.4g)", m ? "; " : "",
                              s[i].key, v, t);
    }
    if (eff == DOCTOR_MASS) {
        /* the correction too: what the doctor changed against what it had to change */
        double dm = model->mass_kg - base->mass_kg, dt = truth->mass_kg - base->mass_kg;
        m += (size_t)snprintf(desc + m, m < dl ? dl - m : 0,
                              "; correction %.3g kg (%.3g), %.2f %%", dm, dt,
                              100 * fabs(dm - dt) / fabs(dt));
    }
    return worst;
}

static int run_case(const struct doccase *c, const char *work, struct outcome *o)
{
    memset(o, 0, sizeof *o);
    o->c = *c;
    o->first = -1;
    char csv[600];
    snprintf(csv, sizeof csv, "%s/%s.csv", work, c->name);
    struct docgen_opts g = docgen_defaults();
    char *sets[DOCCASE_MAX_SETS];
    for (int i = 0; i < c->nsets; i++)
        sets[i] = (char *)c->sets[i];
    g.sets = sets;
    g.nsets = c->nsets;
    g.seed = c->seed;
    struct hb_err e = {0};
    struct plant_params truth, base;
    struct doctor_data d;
    struct doctor_result r;
    if (docgen_run(&g, csv, &truth, &e) < 0 || plant_params_load(&base, c->base, &e) < 0 ||
        doctor_data_load_csv(&d, csv, &e) < 0) {
        snprintf(o->err, sizeof o->err, "%.190s", e.msg);
        return -1;
    }
    struct doctor_opts opt;
    doctor_opts_default(&opt);
    int rc = doctor_run(&d, &base, &opt, &r, &e);
    doctor_data_free(&d);
    remove(csv);
    if (rc < 0) {
        snprintf(o->err, sizeof o->err, "%.190s", e.msg);
        return -1;
    }
    o->ok_run = true;
    o->nsteps = r.nsteps;
    o->gap_before = r.gap_before.total_um;
    o->gap_after = r.gap_after.total_um;
    o->floor = r.gap_floor_um;
    o->runtime_s = r.runtime_s;
    o->cpu_s = r.cpu_s;
    double la[1];
    o->load1 = getloadavg(la, 1) == 1 ? la[0] : NAN;
    o->replays = r.evaluations;
    double prev = r.gap_before.total_um;
    struct doctor_gap gprev = r.gap_before;
    for (int i = 0; i < r.nsteps; i++) {
        const struct doctor_gap *g = &r.steps[i].gap_after;
        o->eff[i] = r.steps[i].effect;
        o->ratio[i] = prev / fmax(g->total_um, r.gap_floor_um);
        bool motor = doctor_effect_channel(r.steps[i].effect) == DOCTOR_CH_MOTOR;
        o->cratio[i] = (motor ? gprev.motor_um : gprev.table_um) /
                       fmax(motor ? g->motor_um : g->table_um, r.gap_floor_um);
        prev = g->total_um;
        gprev = *g;
    }
    o->first = r.nsteps ? r.steps[0].effect : -1;
    bool have1 = false, have2 = c->effect2 < 0;
    for (int i = 0; i < r.nsteps; i++) {
        if (r.steps[i].effect == c->effect)
            have1 = true;
        else if (r.steps[i].effect == c->effect2)
            have2 = true;
        else
            o->extra++;
    }
    o->named = c->effect >= 0 ? have1 && have2 : r.nsteps == 0;
    o->params_ok = true;
    if (c->effect >= 0 && have1)
        o->perr = score_params(c->effect, &r.model, &truth, &base, o->pdesc, sizeof o->pdesc,
                               &o->params_ok);
    if (c->effect2 >= 0 && have2)
        o->perr2 = score_params(c->effect2, &r.model, &truth, &base, o->pdesc, sizeof o->pdesc,
                                &o->params_ok);
    if (c->effect >= 0 && !o->named)
        o->params_ok = false;
    int ls = r.nscreens - 1;
    if (c->effect < 0 && ls >= 0 && r.ncand[ls] > 0)
        snprintf(o->pdesc, sizeof o->pdesc, "%s%s, held-out share %.3g %%",
                 doctor_effect_name(r.cand[ls][0].effect), r.cand[ls][0].refit ? " (refit)" : "",
                 100 * r.cand[ls][0].share_holdout);
    doctor_result_free(&r);
    return 0;
}

/* ---------------------------------------------------------------------------------- */
/* The report                                                                         */
/* ---------------------------------------------------------------------------------- */

static const char *ename(int e)
{
    return e < 0 ? "(none)" : doctor_effect_name(e);
}

static void steps_str(const struct outcome *o, char *b, size_t n)
{
    size_t m = 0;
    b[0] = 0;
    for (int i = 0; i < o->nsteps; i++)
        m +=
            (size_t)snprintf(b + m, m < n ? n - m : 0, "%s%s", i ? ", " : "", ename(o->eff[i]));
    if (!o->nsteps)
        snprintf(b, n, "(none)");
}

static void ratios_str(const struct outcome *o, char *b, size_t n, bool channel)
{
    size_t m = 0;
    b[0] = 0;
    for (int i = 0; i < o->nsteps; i++)
        m += (size_t)snprintf(b + m, m < n ? n - m : 0, "%s%.3g", i ? ", " : "",
                              channel ? o->cratio[i] : o->ratio[i]);
    if (!o->nsteps)
        snprintf(b, n, "-");
}

/* What the summary and the run time count over the matrix: the targets' tallies, and the
 * wall and CPU times and the load of the cases that ran. */
struct tally {
    int right, exact, pok, g5, g5n, fp, pairs_ok, pairs_pok, tn;
    double tmax, tsum, cmax, csum, lmax;
};

/* Counts the single-effect cases (sg), the clean records (cl) and the pairs (pr) into t. */
static void tally_outcomes(struct tally *t, const struct outcome *sg, int nsg,
                           const struct outcome *cl, int ncl, const struct outcome *pr, int npr)
{
    *t = (struct tally){0};
    for (int i = 0; i < nsg; i++) {
        const struct outcome *o = &sg[i];
        t->right += o->first == o->c.effect;
        t->exact += o->named && o->extra == 0 && o->nsteps == 1;
        t->pok += o->first == o->c.effect && o->params_ok;
        for (int s = 0; s < o->nsteps; s++)
            if (o->eff[s] == o->c.effect)
                t->g5n++, t->g5 += o->ratio[s] >= 5;
    }
    for (int i = 0; i < ncl; i++)
        t->fp += cl[i].nsteps > 0;
    for (int i = 0; i < npr; i++) {
        t->pairs_ok += pr[i].named && pr[i].extra == 0;
        t->pairs_pok += pr[i].named && pr[i].params_ok;
    }
    const struct outcome *all[3] = {sg, cl, pr};
    int nall[3] = {nsg, ncl, npr};
    for (int a = 0; a < 3; a++)
        for (int i = 0; i < nall[a]; i++)
            if (all[a][i].ok_run) {
                t->tmax = fmax(t->tmax, all[a][i].runtime_s);
                t->tsum += all[a][i].runtime_s;
                t->cmax = fmax(t->cmax, all[a][i].cpu_s);
                t->csum += all[a][i].cpu_s;
                t->lmax = fmax(t->lmax, all[a][i].load1);
                t->tn++;
            }
}

/* The summary: each target, the matrix's result and whether it is met. */
static void write_summary(FILE *f, const struct tally *t, int nsg, int ncl, int npr, int seeds,
                          double wall_s)
{
    fprintf(f, "### Summary against the targets\n\n");
    fprintf(f,
            "%d single-effect cases (11 effects x 2 magnitudes x %d seeds), %d clean records "
            "(seeds 1-%d), %d pairs; each record 10 s at 10 kHz. The whole matrix took "
            "%.0f s.\n\n",
            nsg, seeds, ncl, ncl, npr, wall_s);
    fprintf(f, "| target | result | met |\n|---|---|---|\n");
    fprintf(f,
            "| the right effect named (first) in >= 95 %% of single-effect cases | %d / %d = "
            "%.1f %% | %s |\n",
            t->right, nsg, 100.0 * t->right / nsg, t->right >= 0.95 * nsg ? "yes" : "**no**");
    fprintf(f, "| ... and nothing else named | %d / %d = %.1f %% | (no target) |\n", t->exact,
            nsg, 100.0 * t->exact / nsg);
    fprintf(f, "| no effect named on clean data, %d seeds | %d false positive%s | %s |\n", ncl,
            t->fp, t->fp == 1 ? "" : "s", t->fp == 0 ? "yes" : "**no**");
    fprintf(f,
            "| parameters within 10 %% (phases within 0.1 rad, harmonics and periods exact) "
            "| %d / %d named cases | %s |\n",
            t->pok, t->right, t->pok == t->right ? "yes" : "**no**");
    fprintf(f,
            "| the gap at least 5x smaller after each accepted effect | %d / %d steps "
            "(single-effect cases) | %s |\n",
            t->g5, t->g5n, t->g5 == t->g5n ? "yes" : "**no**");
    fprintf(f,
            "| a 10 s record at 10 kHz analysed in under 30 s | wall: longest %.1f s, mean "
            "%.1f s (CPU: longest %.1f s, mean %.1f s) | %s |\n",
            t->tmax, t->tn ? t->tsum / t->tn : 0, t->cmax, t->tn ? t->csum / t->tn : 0,
            t->tmax < 30 ? "yes" : "**no**");
    fprintf(f, "| pairs: both effects named, nothing else | %d / %d | (no target) |\n",
            t->pairs_ok, npr);
    fprintf(f, "| pairs: both effects' parameters within 10 %% | %d / %d | (no target) |\n\n",
            t->pairs_pok, npr);
}

/* The confusion matrix: the hidden effect (rows) against the first one named. */
static void write_confusion(FILE *f, const struct outcome *sg, int nsg,
                            const struct outcome *cl, int ncl)
{
    fprintf(f, "### Confusion matrix\n\nRows: the hidden effect (single-effect cases, and the "
               "clean records); columns: the first effect named (`-`: none). Counts over "
               "magnitudes and seeds.\n\n");
    static const char *abbr[DOCTOR_N_EFFECTS] = {"visc", "coul", "strib", "asym",
                                                 "mass", "comp", "back",  "delay",
                                                 "cog",  "lead", "offs"};
    fprintf(f, "| hidden \\ named |");
    for (int j = 0; j < DOCTOR_N_EFFECTS; j++)
        fprintf(f, " %s |", abbr[j]);
    fprintf(f, " - |\n|---|");
    for (int j = 0; j <= DOCTOR_N_EFFECTS; j++)
        fprintf(f, "---|");
    fprintf(f, "\n");
    for (int i = 0; i <= DOCTOR_N_EFFECTS; i++) {
        int cnt[DOCTOR_N_EFFECTS + 1] = {0};
        const struct outcome *set = i < DOCTOR_N_EFFECTS ? sg : cl;
        int n = i < DOCTOR_N_EFFECTS ? nsg : ncl;
        for (int k = 0; k < n; k++) {
            if (i < DOCTOR_N_EFFECTS && set[k].c.effect != i)
                continue;
            int fst = set[k].first;
            cnt[fst < 0 ? DOCTOR_N_EFFECTS : fst]++;
        }
        fprintf(f, "| %s |", i < DOCTOR_N_EFFECTS ? doctor_effect_name(i) : "clean");
        for (int j = 0; j <= DOCTOR_N_EFFECTS; j++)
            fprintf(f,
                    cnt[j] ? (j == i || (i == DOCTOR_N_EFFECTS && j == DOCTOR_N_EFFECTS)
                                  ? " **%d** |"
                                  : " %d |")
                           : " |",
                    cnt[j]);
        fprintf(f, "\n");
    }
}

/* The single-effect cases, one row each: named, the gaps, the ratios, the parameters. */
static void write_singles(FILE *f, const struct outcome *sg, int nsg)
{
    fprintf(f, "\n### Single effects\n\nGap: the systematic RMS output error (um) of the base "
               "model and of the final one; ratio: gap before / max(gap after, the gap floor) "
               "per accepted step. Parameters: fitted (true).\n\n");
    fprintf(f, "| case | magnitude | named | gap before | gap after | ratio | largest param "
               "error | parameters | time (s) |\n|---|---|---|---|---|---|---|---|---|\n");
    for (int i = 0; i < nsg; i++) {
        const struct outcome *o = &sg[i];
        char st[200], ra[100];
        steps_str(o, st, sizeof st);
        ratios_str(o, ra, sizeof ra, false);
        if (!o->ok_run) {
            fprintf(f, "| %s | %s | error: %s | | | | | | |\n", o->c.name, o->c.magnitude,
                    o->err);
            continue;
        }
        fprintf(f, "| %s | %s | %s%s | %.4g | %.3g | %s | %.2g %% | %s | %.1f |\n", o->c.name,
                o->c.magnitude, st, o->first == o->c.effect ? "" : " **(wrong)**",
                o->gap_before, o->gap_after, ra, 100 * o->perr, o->pdesc, o->runtime_s);
    }
}

/* The clean records, one row each: what was named (nothing, if right) and what came
 * closest. */
static void write_clean(FILE *f, const struct outcome *cl, int ncl)
{
    fprintf(f, "\n### Clean data\n\nThe truth is the base model (params/paper.ini); the "
               "doctor must name nothing.\n\n| case | named | gap before (um) | best remaining "
               "| time (s) |\n|---|---|---|---|---|\n");
    for (int i = 0; i < ncl; i++) {
        const struct outcome *o = &cl[i];
        char st[200];
        steps_str(o, st, sizeof st);
        fprintf(f, "| %s | %s | %.3g | %s | %.1f |\n", o->c.name, o->ok_run ? st : o->err,
                o->gap_before, o->pdesc[0] ? o->pdesc : "-", o->runtime_s);
    }
}

/* The pairs, one row each: named, the gaps, the ratios pooled and per channel. */
static void write_pairs(FILE *f, const struct outcome *pr, int npr)
{
    fprintf(f,
            "\n### Pairs\n\nThe first effect at the smaller magnitude, the second at the "
            "larger. Parameters are the final model's (the later step refits the earlier "
            "effect of the same channel jointly). Ratios per step: of the pooled gap (which "
            "still holds the other effect after the first step), and of the gap of the "
            "channel the step's effect acts in.\n\n| case | magnitudes | named | gap before "
            "| gap after | ratio per step, pooled | ratio per step, own channel | largest "
            "param error | parameters | time (s) |\n|---|---|---|---|---|---|---|---|---|---|"
            "\n");
    for (int i = 0; i < npr; i++) {
        const struct outcome *o = &pr[i];
        char st[200], ra[100], rc[100];
        steps_str(o, st, sizeof st);
        ratios_str(o, ra, sizeof ra, false);
        ratios_str(o, rc, sizeof rc, true);
        fprintf(f, "| %s | %s | %s%s | %.4g | %.3g | %s | %s | %.2g %% | %s | %.1f |\n",
                o->c.name, o->c.magnitude, o->ok_run ? st : o->err,
                o->named && !o->extra ? "" : " **(not both / extra)**", o->gap_before,
                o->gap_after, ra, rc, 100 * fmax(o->perr, o->perr2), o->pdesc, o->runtime_s);
    }
}

/* The run time: the means and the longest, then the ten slowest records of all three
 * sets (all, nall). */
static void write_runtime(FILE *f, const struct tally *t, const struct outcome *const all[3],
                          const int nall[3])
{
    fprintf(f,
            "\n### Run time\n\n`doctor_run` on one 10 s record at 10 kHz (100000 samples, "
            "the replay at 80 kHz), 2 threads, on this machine (2 cores): wall time mean "
            "%.1f s, longest %.1f s; CPU time (both threads) mean %.1f s, longest %.1f s; "
            "over %d records. The machine's 1-minute load average reached %.1f during the "
            "matrix (other work shares it: a wall time above the CPU time / 2 is time the "
            "analysis waited for a core). Loading the CSV adds about 0.1 s; `hil doctor` "
            "adds the plots. The ten slowest records:\n\n| case | wall (s) | CPU (s) | load "
            "|\n|---|---|---|---|\n",
            t->tn ? t->tsum / t->tn : 0, t->tmax, t->tn ? t->csum / t->tn : 0, t->cmax, t->tn,
            t->lmax);
    for (int rank = 0; rank < 10; rank++) {
        const struct outcome *best = NULL;
        for (int a = 0; a < 3; a++)
            for (int i = 0; i < nall[a]; i++) {
                const struct outcome *o = &all[a][i];
                if (!o->ok_run)
                    continue;
                int above = 0; /* how many are slower */
                for (int b = 0; b < 3; b++)
                    for (int j = 0; j < nall[b]; j++)
                        above += all[b][j].ok_run && all[b][j].runtime_s > o->runtime_s;
                if (above == rank)
                    best = o;
            }
        if (best)
            fprintf(f, "| %s | %.1f | %.1f | %.1f |\n", best->c.name, best->runtime_s,
                    best->cpu_s, best->load1);
    }
}

/* The results section of docs/doctor.md, from the matrix's outcomes. */
static void write_results(FILE *f, const struct outcome *sg, int nsg, const struct outcome *cl,
                          int ncl, const struct outcome *pr, int npr, int seeds, double wall_s)
{
    struct tally t;
    tally_outcomes(&t, sg, nsg, cl, ncl, pr, npr);
    write_summary(f, &t, nsg, ncl, npr, seeds, wall_s);
    write_confusion(f, sg, nsg, cl, ncl);
    write_singles(f, sg, nsg);
    write_clean(f, cl, ncl);
    write_pairs(f, pr, npr);
    const struct outcome *const all[3] = {sg, cl, pr};
    const int nall[3] = {nsg, ncl, npr};
    write_runtime(f, &t, all, nall);
}

static int copy_template(const char *tpl, FILE *out, const struct outcome *sg, int nsg,
                         const struct outcome *cl, int ncl, const struct outcome *pr, int npr,
                         int seeds, double wall, const struct indeval_opts *io)
{
    FILE *t = fopen(tpl, "r");
    if (!t)
        return -errno;
    char line[4096];
    while (fgets(line, sizeof line, t)) {
        if (!strncmp(line, "@RESULTS@", 9)) {
            if (nsg)
                write_results(out, sg, nsg, cl, ncl, pr, npr, seeds, wall);
            else
                fprintf(out, "(not run: doctor_eval --seeds 0)\n");
        }
        else if (!strncmp(line, "@INDEPENDENT@", 13))
            indeval_report(io, out);
        else
            fputs(line, out);
    }
    fclose(t);
    return 0;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"out", required_argument, 0, 'o'},
                                         {"template", required_argument, 0, 't'},
                                         {"work", required_argument, 0, 'w'},
                                         {"seeds", required_argument, 0, 's'},
                                         {"clean", required_argument, 0, 'c'},
                                         {"ind-seeds", required_argument, 0, 'i'},
                                         {"ind-duration", required_argument, 0, 'd'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *out = "docs/doctor.md", *tpl = "tools/eval/doctor.md.in";
    const char *work = "build/doctor-eval";
    int seeds = 3, nclean = 20, c;
    struct indeval_opts io = {.seeds = 2, .duration_s = 30};
    while ((c = getopt_long(argc, argv, "o:t:w:s:c:i:d:h", opts, NULL)) != -1) {
        switch (c) {
        case 'o':
            out = optarg;
            break;
        case 't':
            tpl = optarg;
            break;
        case 'w':
            work = optarg;
            break;
        case 's':
            seeds = atoi(optarg);
            break;
        case 'c':
            nclean = atoi(optarg);
            break;
        case 'i':
            io.seeds = atoi(optarg);
            break;
        case 'd':
            io.duration_s = atof(optarg);
            break;
        case 'h':
            printf("usage: doctor_eval [--out docs/doctor.md] [--template T] [--work DIR] "
                   "[--seeds N] [--clean N] [--ind-seeds N] [--ind-duration S]\n"
                   "  the bench's own model (docgen): --seeds per effect and magnitude, --clean "
                   "records;\n  the independent simulator (indsim): --ind-seeds per "
                   "variation, records of --ind-duration s\n");
            return 0;
        default:
            return 1;
        }
    }
    if (seeds < 0 || seeds > 20 || nclean < 0 || nclean > 100 || io.seeds < 1 ||
        io.seeds > 10 || !(io.duration_s >= 2 && io.duration_s <= 60)) {
        fprintf(stderr, "doctor_eval: --seeds 0..20 (0: not the bench's own matrix), --clean "
                        "0..100, --ind-seeds 1..10, "
                        "--ind-duration 2..60\n");
        return 1;
    }
    mkdir(work, 0755);
    if (seeds == 0)
        nclean = 0;
    int nsg = DOCTOR_N_EFFECTS * 2 * seeds, npr = seeds ? DOCCASE_NPAIRS * 2 : 0;
    struct outcome *sg = calloc((size_t)nsg + 1, sizeof *sg),
                   *cl = calloc((size_t)nclean + 1, sizeof *cl);
    struct outcome *pr = calloc((size_t)npr + 1, sizeof *pr);
    if (!sg || !cl || !pr)
        return 1;
    double t0 = now_s();
    int k = 0;
    for (int eff = 0; eff < DOCTOR_N_EFFECTS; eff++)
        for (int m = 0; m < 2; m++)
            for (int s = 1; s <= seeds; s++) {
                struct doccase dc;
                doccase_single(&dc, eff, m, (uint64_t)s);
                run_case(&dc, work, &sg[k]);
                char st[200];
                steps_str(&sg[k], st, sizeof st);
                printf("%-28s %-24s -> %-30s %5.1f s%s\n", dc.name, dc.magnitude,
                       sg[k].ok_run ? st : sg[k].err, sg[k].runtime_s,
                       sg[k].first == eff ? "" : "  WRONG");
                fflush(stdout);
                k++;
            }
    for (int s = 1; s <= nclean; s++) {
        struct doccase dc;
        doccase_clean(&dc, (uint64_t)s);
        run_case(&dc, work, &cl[s - 1]);
        char st[200];
        steps_str(&cl[s - 1], st, sizeof st);
        printf("%-28s %-24s -> %-30s %5.1f s%s\n", dc.name, "",
               cl[s - 1].ok_run ? st : cl[s - 1].err, cl[s - 1].runtime_s,
               cl[s - 1].nsteps ? "  FALSE POSITIVE" : "");
        fflush(stdout);
    }
    for (int i = 0; i < npr; i++) {
        struct doccase dc;
        doccase_pair(&dc, i / 2, (uint64_t)(i % 2 + 1));
        run_case(&dc, work, &pr[i]);
        char st[200];
        steps_str(&pr[i], st, sizeof st);
        printf("%-28s %-24s -> %-30s %5.1f s%s\n", dc.name, "", pr[i].ok_run ? st : pr[i].err,
               pr[i].runtime_s, pr[i].named && !pr[i].extra ? "" : "  (not both / extra)");
        fflush(stdout);
    }
    double wall = now_s() - t0;
    io.work = work;
    if (indeval_run(&io, stdout) < 0) {
        fprintf(stderr, "doctor_eval: out of memory\n");
        return 1;
    }
    FILE *f = fopen(out, "w");
    if (!f) {
        fprintf(stderr, "doctor_eval: %s: %s\n", out, strerror(errno));
        return 1;
    }
    int rc = copy_template(tpl, f, sg, nsg, cl, nclean, pr, npr, seeds, wall, &io);
    fclose(f);
    if (rc < 0) {
        fprintf(stderr, "doctor_eval: %s: %s\n", tpl, strerror(-rc));
        return 1;
    }
    printf("wrote %s (%.0f s)\n", out, wall);
    free(sg), free(cl), free(pr);
    indeval_free(&io);
    return 0;
}
