/* plot: PNG plots of a run with gnuplot (gnuplot-nox): position, following error and
 * command voltage against time, and overlays of several runs.
 *
 *     bool ok[PLOT_RUN_NPNG];
 *     plot_run(&log, "runs/x", ok, &e);   // runs/x/{position,following_error,command}.png
 */
#ifndef HIL_HIL_PLOT_H
#define HIL_HIL_PLOT_H

#include "common/err.h"
#include "hil/runlog.h"

#include <stdbool.h>

#define PLOT_RUN_NPNG 3

/* The PNGs of plot_run: position.png, following_error.png, command.png. */
extern const char *const plot_run_pngs[PLOT_RUN_NPNG];

/* Writes DIR/plot.dat (decimated) and the three PNGs; written[i] says whether
 * plot_run_pngs[i] is there whole (gnuplot says nothing when it cannot write one, a full
 * disk leaves it empty or cut: such a PNG is removed). Returns 0 when all are, or
 * negative errno (gnuplot missing or failing, plot.dat or a PNG not written: the message
 * names it). */
int plot_run(const struct runlog *l, const char *dir, bool written[PLOT_RUN_NPNG],
             struct hil_err *e);

/* Whether path is a whole PNG: PNG's signature first and its IEND chunk last, which a
 * writer cut short does not leave. */
bool plot_png_whole(const char *path);

/* Runs gnuplot on script (its working directory dir). Returns 0 or -errno. */
int plot_gnuplot(const char *dir, const char *script, struct hil_err *e);

#endif
