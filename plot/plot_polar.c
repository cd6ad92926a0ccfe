/* The circular test's polar plot (plot/plot.h, plot_polar). */
#include "plot/plot.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "rundir/outdir.h"

/* Each division is this share of the nominal circle's plotted radius (1). */
#define DIV_FRAC 0.1
#define NDIV 4

/* The round scale (1, 2 or 5 x 10^k um a division) that keeps peak within NDIV. */
static double div_um(double peak_um)
{
    double need = fmax(peak_um / NDIV, 0.1);
    double p = pow(10, floor(log10(need)));
    static const double steps[] = {1, 2, 5, 10};
    for (int i = 0; i < 4; i++)
        if (steps[i] * p >= need * (1 - 1e-12))
            return steps[i] * p;
    return 10 * p;
}

int plot_polar(const char *dir, const char *name, const struct circ_eval *cw,
               const struct circ_eval *ccw, const struct circ_pair_result *pair,
               struct hb_err *e)
{
    if (!cw && !ccw)
        return hb_err_set(e, -EINVAL, "polar plot %s: no direction to plot", name);
    const struct circ_eval *one = ccw ? ccw : cw;
    const double *pcw = cw ? circ_profile_um(cw, false) : NULL;
    const double *pccw = ccw ? circ_profile_um(ccw, false) : NULL;
    if ((cw && !pcw) || (ccw && !pccw))
        return hb_err_set(e, -EINVAL,
                           "polar plot %s: a direction is not finished (circ_finish)", name);
    double peak = 0;
    for (int k = 0; k < CIRC_GRID_N; k++) {
        if (pcw)
            peak = fmax(peak, fabs(pcw[k]));
        if (pccw)
            peak = fmax(peak, fabs(pccw[k]));
    }
    double div = div_um(peak), mag = DIV_FRAC / div; /* plot units per um */
    char dat[256], png[256];
    snprintf(dat, sizeof dat, "%.200s.dat", name);
    snprintf(png, sizeof png, "%.200s.png", name);
    FILE *f = outdir_fopen(dir, dat, e);
    if (!f)
        return -EIO;
    fprintf(f, "# angle_deg dev_cw_um dev_ccw_um x_cw y_cw x_ccw y_ccw (%g um/div)\n", div);
    for (int s = 0; s <= CIRC_GRID_N; s++) {
        int k = s % CIRC_GRID_N; /* the first bin again closes the curve */
        double th = k * 2 * M_PI / CIRC_GRID_N;
        double dc = pcw ? pcw[k] : NAN, dd = pccw ? pccw[k] : NAN;
        double rc = 1 + dc * mag, rd = 1 + dd * mag;
        fprintf(f, "%.2f %.5f %.5f %.6f %.6f %.6f %.6f\n", k * 360.0 / CIRC_GRID_N, dc, dd,
                rc * cos(th), rc * sin(th), rd * cos(th), rd * sin(th));
    }
    int rc = outdir_fclose(f, dir, dat, e);
    if (rc < 0)
        return rc;

    char title[512], gs[160] = "", fs[160] = "";
    if (cw && ccw) {
        snprintf(gs, sizeof gs, "G (min. zone) = %.2f / %.2f um", cw->res.g_mz_um,
                 ccw->res.g_mz_um);
        snprintf(fs, sizeof fs, "F = %.2f / %.2f um (CW / CCW)", cw->res.f_um, ccw->res.f_um);
    } else {
        snprintf(gs, sizeof gs, "G (min. zone) = %.2f um", one->res.g_mz_um);
        snprintf(fs, sizeof fs, "F = %.2f um (%s)", one->res.f_um, cw ? "CW" : "CCW");
    }
    double h = pair ? pair->h_um : cw && ccw ? circ_hysteresis_um(cw, ccw) : NAN;
    char hs[64] = "";
    if (isfinite(h))
        snprintf(hs, sizeof hs, ", H = %.2f um", h);
    char feed[64] = "";
    if (one->spec.feed_mm_min > 0)
        snprintf(feed, sizeof feed, ", %g mm/min", one->spec.feed_mm_min);
    snprintf(title, sizeof title, "Circular test R = %g mm%s\\n%s, %s%s", one->spec.r_m * 1e3,
             feed, gs, fs, hs);

    char script[4096];
    int n = snprintf(
        script, sizeof script,
        "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) { set terminal pngcairo size 800,800 } "
        "else { set terminal png size 800,800 }\nset termoption noenhanced\n"
        "set output '%s'\nset datafile missing 'nan'\nset size square\nunset border\n"
        "unset xtics\nunset ytics\nset xrange [-1.75:1.75]\nset yrange [-1.75:1.75]\n"
        "set title \"%s\"\nset key bottom right\n"
        "set label 1 'scale: %g um/div (magnified about the nominal circle)' at graph 0.02, "
        "graph 0.04\n"
        "set label 2 '0 deg' at 1.5, 0.06\nset label 3 '90 deg' at 0.04, 1.55\n"
        "set label 4 '180 deg' right at -1.5, 0.06\nset label 5 '270 deg' at 0.04, -1.55\n"
        "set label 6 '+%d div' at %g, %g font ',8'\nset label 7 '-%d div' at %g, %g font ',8'\n"
        "set arrow 1 from -1.55, 0 to 1.55, 0 nohead lc 'gray70'\n"
        "set arrow 2 from 0, -1.55 to 0, 1.55 nohead lc 'gray70'\n"
        "set parametric\nset trange [0:2*pi]\nset samples 721\n"
        "plot for [k=-%d:%d] (1 + k*%g)*cos(t), (1 + k*%g)*sin(t) w l dt 3 lc 'gray60' "
        "notitle, "
        "cos(t), sin(t) w l lw 2 lc 'black' t 'nominal', "
        "'%s' u 4:5 w l lw 1.5 lc rgb '#d62728' t 'CW', "
        "'' u 6:7 w l lw 1.5 lc rgb '#1f77b4' t 'CCW'\n"
        "set output\n",
        png, title, div, NDIV, (1 + NDIV * DIV_FRAC) * M_SQRT1_2,
        (1 + NDIV * DIV_FRAC) * M_SQRT1_2, NDIV, (1 - NDIV * DIV_FRAC) * M_SQRT1_2,
        (1 - NDIV * DIV_FRAC) * M_SQRT1_2, NDIV, NDIV, DIV_FRAC, DIV_FRAC, dat);
    if (n < 0 || (size_t)n >= sizeof script)
        return hb_err_set(e, -ENAMETOOLONG, "polar plot %s: name too long", name);
    rc = plot_gnuplot(dir, script, e);
    char path[1200];
    snprintf(path, sizeof path, "%.900s/%s", dir, png);
    if (!plot_png_whole(path)) {
        unlink(path);
        if (rc < 0)
            return rc;
        return hb_err_set(e, -EIO,
                           "gnuplot did not write %s whole (missing, empty or cut "
                           "short); what there was of it is removed",
                           path);
    }
    return rc;
}
