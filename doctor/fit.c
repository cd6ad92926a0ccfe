/* Nonlinear least squares over the parameters of a set of candidates (GSL's
 * gsl_multifit_nlinear, Levenberg-Marquardt trust region). The residual is the replay's
 * noise-normalised output error; the Jacobian is a forward difference with a step of
 * about 1 % of a parameter's unit (the replay has stick/slip events at substep
 * resolution, so a step near machine precision would measure their jitter, not the
 * slope). */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_blas.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_multifit_nlinear.h>

#include "doctor/priv.h"

struct fctx {
    struct doctor_ctx *c;
    struct doctor_fit *f;
    size_t p, n;
    gsl_vector *xlast, *flast; /* the last evaluation, reused by the Jacobian */
    bool have;
    int rc;
};

static void params_at(const struct doctor_fit *f, const double *x, struct plant_params *p)
{
    *p = f->p0;
    size_t j = 0;
    for (int b = 0; b < f->nb; b++) {
        doctor_cand_apply(f->k[b], x + j, p);
        j += (size_t)f->k[b]->np;
    }
}

void doctor_fit_params(const struct doctor_fit *f, struct plant_params *p)
{
    double x[DOC_FIT_MAXB * DOC_CAND_MAXP];
    size_t j = 0;
    for (int b = 0; b < f->nb; b++)
        for (int i = 0; i < f->k[b]->np; i++)
            x[j++] = f->k[b]->z[i];
    params_at(f, x, p);
}

static int eval_at(struct fctx *fc, const gsl_vector *x, gsl_vector *out)
{
    struct plant_params p;
    params_at(fc->f, x->data, &p);
    int rc = doctor_replay(fc->c, &p, fc->f->sel, fc->f->ch, out->data, NULL, NULL, NULL);
    if (rc == -ENOMEM)
        fc->rc = rc;
    return rc == -ENOMEM ? GSL_ENOMEM : GSL_SUCCESS;
}

static int f_cb(const gsl_vector *x, void *arg, gsl_vector *out)
{
    struct fctx *fc = arg;
    int rc = eval_at(fc, x, out);
    gsl_vector_memcpy(fc->xlast, x);
    gsl_vector_memcpy(fc->flast, out);
    fc->have = true;
    return rc;
}

static int df_cb(const gsl_vector *x, void *arg, gsl_matrix *J)
{
    struct fctx *fc = arg;
    bool same = fc->have;
    for (size_t j = 0; same && j < fc->p; j++)
        same = gsl_vector_get(x, j) == gsl_vector_get(fc->xlast, j);
    if (!same) {
        int rc = f_cb(x, arg, fc->flast);
        if (rc)
            return rc;
    }
    gsl_vector *xh = gsl_vector_alloc(fc->p), *fh = gsl_vector_alloc(fc->n);
    gsl_vector *f0 = gsl_vector_alloc(fc->n);
    if (!xh || !fh || !f0) {
        gsl_vector_free(xh), gsl_vector_free(fh), gsl_vector_free(f0);
        return GSL_ENOMEM;
    }
    gsl_vector_memcpy(f0, fc->flast);
    int rc = GSL_SUCCESS;
    for (size_t j = 0; j < fc->p && !rc; j++) {
        gsl_vector_memcpy(xh, x);
        double xj = gsl_vector_get(x, j);
        double h = 1e-2 + 1e-4 * fabs(xj);
        gsl_vector_set(xh, j, xj + h);
        rc = eval_at(fc, xh, fh);
        for (size_t i = 0; i < fc->n; i++)
            gsl_matrix_set(J, i, j, (gsl_vector_get(fh, i) - gsl_vector_get(f0, i)) / h);
    }
    gsl_vector_free(xh), gsl_vector_free(fh), gsl_vector_free(f0);
    return rc;
}

static int by_effect(const void *a, const void *b)
{
    const struct doctor_cand *x = *(struct doctor_cand *const *)a,
                             *y = *(struct doctor_cand *const *)b;
    return x->eff - y->eff;
}

int doctor_fit_run(struct doctor_ctx *c, struct doctor_fit *f, struct hb_err *e)
{
    /* Vocabulary order: coulomb before stribeck before the asymmetry, so each writes
     * its keys relative to what the earlier ones set (effects.c). */
    qsort(f->k, (size_t)f->nb, sizeof f->k[0], by_effect);
    size_t p = 0;
    for (int b = 0; b < f->nb; b++)
        p += (size_t)f->k[b]->np;
    size_t nper = doctor_nres(c, f->sel);
    size_t n = nper * (size_t)(((f->ch & DOC_CH_M) != 0) + ((f->ch & DOC_CH_T) != 0));
    f->ok = false;
    memset(f->se, 0, sizeof f->se);
    if (p == 0 || n <= p)
        return hb_err_set(e, -EINVAL, "fit: %zu parameters for %zu residuals", p, n);
    gsl_set_error_handler_off();
    struct fctx fc = {c, f, p, n, gsl_vector_alloc(p), gsl_vector_alloc(n), false, 0};
    gsl_vector *x = gsl_vector_alloc(p);
    gsl_matrix *cov = gsl_matrix_alloc(p, p);
    gsl_multifit_nlinear_parameters fp = gsl_multifit_nlinear_default_parameters();
    gsl_multifit_nlinear_workspace *w =
        x && cov && fc.xlast && fc.flast
            ? gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &fp, n, p)
            : NULL;
    int rc = 0;
    if (!w) {
        rc = hb_err_set(e, -ENOMEM, "fit: out of memory (%zu x %zu)", n, p);
        goto out;
    }
    size_t j = 0;
    for (int b = 0; b < f->nb; b++)
        for (int i = 0; i < f->k[b]->np; i++)
            gsl_vector_set(x, j++, f->k[b]->z[i]);
    gsl_multifit_nlinear_fdf fdf = {f_cb, df_cb, NULL, n, p, &fc, 0, 0, 0};
    int g = gsl_multifit_nlinear_init(x, &fdf, w);
    if (g == GSL_SUCCESS) {
        int info;
        g = gsl_multifit_nlinear_driver((size_t)f->maxiter, 1e-4, 1e-8, 1e-9, NULL, NULL, &info,
                                        w);
    }
    if (fc.rc == -ENOMEM) {
        rc = hb_err_set(e, -ENOMEM, "fit: out of memory in the replay");
        goto out;
    }
    /* Reaching the iteration limit or making no further progress still leaves the best
     * point found; only a failure to start is an error. */
    if (g != GSL_SUCCESS && g != GSL_EMAXITER && g != GSL_ENOPROG && g != GSL_ETOLX &&
        g != GSL_ETOLF && g != GSL_ETOLG) {
        rc = hb_err_set(e, -EIO, "fit: GSL: %s", gsl_strerror(g));
        goto out;
    }
    gsl_vector *xs = gsl_multifit_nlinear_position(w);
    gsl_vector *fs = gsl_multifit_nlinear_residual(w);
    double chi2;
    gsl_blas_ddot(fs, fs, &chi2);
    f->chi2 = chi2;
    f->iters = (int)gsl_multifit_nlinear_niter(w);
    j = 0;
    for (int b = 0; b < f->nb; b++)
        for (int i = 0; i < f->k[b]->np; i++)
            f->k[b]->z[i] = gsl_vector_get(xs, j++);
    /* Standard errors: (J^T J)^-1 scaled by the reduced chi^2 (>= 1), so that a fit
     * that leaves systematic residuals does not claim the noise-limited precision. */
    gsl_matrix *J = gsl_multifit_nlinear_jac(w);
    if (gsl_multifit_nlinear_covar(J, 1e-12, cov) == GSL_SUCCESS) {
        double red = fmax(1.0, chi2 / (double)(n - p));
        for (size_t i = 0; i < p; i++)
            f->se[i] = sqrt(fmax(0, gsl_matrix_get(cov, i, i)) * red);
    }
    f->ok = true;
out:
    gsl_multifit_nlinear_free(w);
    gsl_vector_free(x);
    gsl_matrix_free(cov);
    gsl_vector_free(fc.xlast);
    gsl_vector_free(fc.flast);
    return rc;
}
