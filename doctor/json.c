/* doctor.json: the result of a run. docs/doctor.md lists the keys. */
#include <errno.h>
#include <math.h>
#include <stdio.h>

#include "doctor/doctor.h"

static void jstr(FILE *f, const char *s)
{
    fputc('"', f);
    for (; *s; s++) {
        unsigned char ch = (unsigned char)*s;
        if (ch == '"' || ch == '\\')
            fprintf(f, "\\%c", ch);
        else if (ch < 0x20)
            fprintf(f, "\\u%04x", ch);
        else
            fputc(ch, f);
    }
    fputc('"', f);
}

/* JSON has no NaN or infinity: null. */
static void jnum(FILE *f, double x)
{
    if (isfinite(x))
        fprintf(f, "%.6g", x);
    else
        fputs("null", f);
}

static void gap_detail(FILE *f, const struct doctor_gap *g)
{
    fprintf(f, "{\"motor_um\": ");
    jnum(f, g->motor_um);
    fprintf(f, ", \"table_um\": ");
    jnum(f, g->table_um);
    fprintf(f, ", \"rms_motor_um\": ");
    jnum(f, g->rms_motor_um);
    fprintf(f, ", \"rms_table_um\": ");
    jnum(f, g->rms_table_um);
    fprintf(f, "}");
}

static void params(FILE *f, const struct doctor_param *p, int n, int what)
{
    fputc('{', f);
    for (int i = 0; i < n; i++) {
        fprintf(f, "%s", i ? ", " : "");
        jstr(f, p[i].key);
        fprintf(f, ": ");
        jnum(f, what == 0 ? p[i].value : what == 1 ? p[i].se : p[i].before);
    }
    fputc('}', f);
}

static void evidence(FILE *f, const struct doctor_evidence *ev, const char *ind)
{
    fprintf(f, "{\n%s  \"delta_chi2\": ", ind);
    jnum(f, ev->dchi2);
    fprintf(f, ",\n%s  \"delta_bic\": ", ind);
    jnum(f, ev->dbic);
    fprintf(f, ",\n%s  \"parameters\": %d,\n%s  \"samples\": ", ind, ev->k, ind);
    jnum(f, ev->n_samples);
    fprintf(f, ",\n%s  \"z_windows\": ", ind);
    jnum(f, ev->z_windows);
    fprintf(f, ",\n%s  \"windows_better\": ", ind);
    jnum(f, ev->frac_better);
    fprintf(f, ",\n%s  \"z_holdout\": [", ind);
    jnum(f, ev->z_holdout[0]);
    fprintf(f, ", ");
    jnum(f, ev->z_holdout[1]);
    fprintf(f, "],\n%s  \"split\": ", ind);
    jnum(f, ev->split);
    fprintf(f, ",\n%s  \"lookalike\": ", ind);
    if (ev->lookalike >= 0)
        jstr(f, doctor_effect_name(ev->lookalike));
    else
        fputs("null", f);
    fprintf(f, ",\n%s  \"lookalike_delta_bic\": ", ind);
    jnum(f, ev->lookalike_dbic);
    fprintf(f, ",\n%s  \"verdict\": ", ind);
    jstr(f, ev->verdict);
    fprintf(f, "\n%s}", ind);
}

static void analysis(FILE *f, const struct doctor_analysis *a)
{
    fprintf(f, "{");
    for (int v = 0; v < DOCTOR_N_VARS; v++) {
        fprintf(f, "%s\"%s\": ", v ? ", " : "", doctor_var_name(v));
        jnum(f, a->eta2[v]);
    }
    fprintf(f, ", \"xcorr_table_drive_force\": ");
    jnum(f, a->xcorr_u);
    fprintf(f, ", \"xcorr_table_drive_force_lag_ms\": ");
    jnum(f, a->xcorr_u_lag_ms);
    fprintf(f, ", \"xcorr_table_velocity\": ");
    jnum(f, a->xcorr_v);
    fprintf(f, ", \"xcorr_table_velocity_lag_ms\": ");
    jnum(f, a->xcorr_v_lag_ms);
    fprintf(f, ", \"force_residual_rms_n\": ");
    jnum(f, a->force_rms_n);
    fprintf(f, "}");
}

int doctor_write_json(const struct doctor_result *r, const char *input, const char *params_path,
                      FILE *f)
{
    fprintf(f, "{\n  \"input\": ");
    jstr(f, input);
    fprintf(f, ",\n  \"params\": ");
    jstr(f, params_path);
    fprintf(f, ",\n  \"samples\": %zu,\n  \"plant_hz\": ", r->n);
    jnum(f, r->plant_hz);
    fprintf(f, ",\n  \"window_s\": ");
    jnum(f, r->window_s);
    fprintf(f, ",\n  \"windows\": %zu,\n", r->n_windows);
    fprintf(f,
            "  \"gap_metric\": {\"name\": \"systematic_rms_output_error\", \"unit\": \"um\", "
            "\"description\": \"RMS over the record of the output error of the motor "
            "(re-initialised window replay) and table (transmission replay) positions, "
            "pooled, with the variance of the measurement noise estimated from the data "
            "subtracted\"},\n");
    fprintf(f, "  \"gap_before\": ");
    jnum(f, r->gap_before.total_um);
    fprintf(f, ",\n  \"gap_after\": ");
    jnum(f, r->gap_after.total_um);
    fprintf(f, ",\n  \"gap_floor\": ");
    jnum(f, r->gap_floor_um);
    fprintf(f, ",\n  \"gap_before_channels\": ");
    gap_detail(f, &r->gap_before);
    fprintf(f, ",\n  \"gap_after_channels\": ");
    gap_detail(f, &r->gap_after);
    fprintf(f, ",\n  \"noise\": {\"motor_um\": ");
    jnum(f, r->noise_motor_um);
    fprintf(f, ", \"table_um\": ");
    jnum(f, r->noise_table_um);
    fprintf(f, "},\n  \"steps\": [");
    double prev = r->gap_before.total_um;
    for (int i = 0; i < r->nsteps; i++) {
        const struct doctor_step *s = &r->steps[i];
        fprintf(f, "%s\n    {\n      \"effect\": ", i ? "," : "");
        jstr(f, doctor_effect_name(s->effect));
        fprintf(f, ",\n      \"refit\": %s,\n      \"params\": ", s->refit ? "true" : "false");
        params(f, s->params, s->nparams, 0);
        fprintf(f, ",\n      \"params_se\": ");
        params(f, s->params, s->nparams, 1);
        fprintf(f, ",\n      \"params_before\": ");
        params(f, s->params, s->nparams, 2);
        fprintf(f, ",\n      \"refit_jointly\": ");
        params(f, s->refit_params, s->nrefit, 0);
        fprintf(f, ",\n      \"evidence\": ");
        evidence(f, &s->ev, "      ");
        fprintf(f, ",\n      \"signature\": {\"variable\": ");
        jstr(f, doctor_var_name(s->signature));
        fprintf(f, ", \"eta2_before\": ");
        jnum(f, s->eta2_before);
        fprintf(f, ", \"eta2_after\": ");
        jnum(f, s->eta2_after);
        fprintf(f, "},\n      \"gap_after\": ");
        jnum(f, s->gap_after.total_um);
        fprintf(f, ",\n      \"gap_after_channels\": ");
        gap_detail(f, &s->gap_after);
        fprintf(f, ",\n      \"gap_ratio\": ");
        jnum(f, prev / fmax(s->gap_after.total_um, r->gap_floor_um));
        fprintf(f, "\n    }");
        prev = s->gap_after.total_um;
    }
    fprintf(f, "%s],\n  \"stop_reason\": ", r->nsteps ? "\n  " : "");
    jstr(f, r->stop_reason);
    fprintf(f, ",\n  \"last_screening\": [");
    for (int i = 0; i < r->ncand_last; i++) {
        const struct doctor_candidate *c = &r->cand_last[i];
        fprintf(f, "%s\n    {\"effect\": ", i ? "," : "");
        jstr(f, doctor_effect_name(c->effect));
        fprintf(f, ", \"refit\": %s, \"delta_bic\": ", c->refit ? "true" : "false");
        jnum(f, c->dbic);
        fprintf(f, ", \"confirmed\": %s", c->confirmed ? "true" : "false");
        if (c->confirmed) {
            fprintf(f, ", \"evidence\": ");
            evidence(f, &c->ev, "    ");
        }
        fprintf(f, "}");
    }
    fprintf(f, "%s],\n  \"analysis_before\": ", r->ncand_last ? "\n  " : "");
    analysis(f, &r->analysis_before);
    fprintf(f, ",\n  \"analysis_after\": ");
    analysis(f, &r->analysis_after);
    fprintf(f, ",\n  \"runtime_s\": ");
    jnum(f, r->runtime_s);
    fprintf(f, ",\n  \"cpu_s\": ");
    jnum(f, r->cpu_s);
    fprintf(f, ",\n  \"replays\": %d\n}\n", r->evaluations);
    fflush(f);
    return ferror(f) ? -EIO : 0;
}
