/* plot: PNG plots of a run with gnuplot (gnuplot-nox): position, following error and
 * command voltage against time, overlays of several runs, and the circular test's
 * polar plot (plot/plot_polar.c, on contour/circle.h).
 *
 *     bool ok[PLOT_RUN_NPNG];
 *     plot_run(&log, "runs/x", ok, &e);   // runs/x/{position,following_error,command}.png
 *     plot_polar("runs/x", "circle", &cw, &ccw, &pair, &e);   // runs/x/circle.{dat,png}
 */
#ifndef HIL_PLOT_PLOT_H
#define HIL_PLOT_PLOT_H

#include "common/err.h"
#include "contour/circle.h"
#include "runlog/runlog.h"

#include <stdbool.h>
#include <stddef.h>

#define PLOT_RUN_NPNG 3

/* The PNGs of plot_run: position.png, following_error.png, command.png. */
extern const char *const plot_run_pngs[PLOT_RUN_NPNG];

/* Writes DIR/plot.dat (decimated) and the three PNGs; written[i] says whether
 * plot_run_pngs[i] is there whole (gnuplot says nothing when it cannot write one, a full
 * disk leaves it empty or cut: such a PNG is removed). Returns 0 when all are, or
 * negative errno (gnuplot missing or failing, plot.dat or a PNG not written: the message
 * names it). */
int plot_run(const struct runlog *l, const char *dir, bool written[PLOT_RUN_NPNG],
             struct hb_err *e);

/* Whether path is a whole PNG: PNG's signature first and its IEND chunk last, which a
 * writer cut short does not leave. */
bool plot_png_whole(const char *path);

/* The ballbar's polar plot of a circular test: r(theta) - R about the nominal centre
 * (what F and H see), magnified about the nominal circle drawn as the unit circle, each
 * division 1/10 of its radius and worth a round 1, 2 or 5 x 10^k um chosen so that the
 * largest deviation stays within 4 divisions; the scale (um per division) is written
 * on the plot, the title holds G (minimum zone), F and, with both directions, H. cw or
 * ccw may be NULL (not both), and so may pair; each given one must be finished. Writes
 * DIR/NAME.dat (angle_deg, dev_cw_um, dev_ccw_um and the plotted x y of each) and
 * DIR/NAME.png. Returns 0, -EINVAL (nothing to plot, not finished), or what writing
 * the data or gnuplot returned (the message names the file). */
int plot_polar(const char *dir, const char *name, const struct circ_eval *cw,
               const struct circ_eval *ccw, const struct circ_pair_result *pair,
               struct hb_err *e);

/* Runs gnuplot on script (its working directory dir). Returns 0 or -errno. */
int plot_gnuplot(const char *dir, const char *script, struct hb_err *e);

/* Names (an effect, a scenario key, a value) print in the plots as written. gnuplot's
 * enhanced text would make the "_a" of friction_asymmetry a subscript a: the run's,
 * the polar, the sweep's and the campaign's plots set their terminal noenhanced; hil
 * doctor's keep enhanced text for the units (mm/s^2) and put each name through
 * plot_text. */

/* Copies s to out (n bytes) as the text of a gnuplot '...' string that prints as
 * written in enhanced text: each of its control characters (^ _ @ & ~ { } and the
 * backslash) behind a backslash, a quote doubled. A text that does not fit whole is
 * cut before the character that does not fit. Returns out. */
const char *plot_text(const char *s, char *out, size_t n);

/* The gnuplot script of hil doctor's plots (residual_time.png and a
 * residual_stepN_EFFECT.png per step, of the .dat files hil/doctor.c writes beside
 * them) into script (size bytes). Returns its length, as snprintf: size or more when it
 * did not fit. */
struct doctor_result;
int plot_doctor_script(const struct doctor_result *r, char *script, size_t size);

/* The gnuplot script of hil sweep's overlays of key's values v[0 .. nv-1]
 * (overlay.png, overlay_fe.png, of overlay.dat) into script (size bytes). Returns its
 * length, as snprintf. */
int plot_sweep_script(const char *key, char *const *v, int nv, char *script, size_t size);

#endif
