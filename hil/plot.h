/* plot: PNG plots of a run with gnuplot (gnuplot-nox): position, following error and
 * command voltage against time, and overlays of several runs.
 *
 *     plot_run(&log, "runs/x", &e);     // runs/x/{position,following_error,command}.png
 */
#ifndef HIL_HIL_PLOT_H
#define HIL_HIL_PLOT_H

#include "common/err.h"
#include "hil/runlog.h"

/* Writes DIR/plot.dat (decimated) and the three PNGs. Returns 0 or negative errno
 * (gnuplot missing or failing: the message says so). */
int plot_run(const struct runlog *l, const char *dir, struct hil_err *e);

/* Runs gnuplot on script (its working directory dir). Returns 0 or -errno. */
int plot_gnuplot(const char *dir, const char *script, struct hil_err *e);

#endif
