/* xy: the contour figures of a run of two axes, from its run.lcm (runlog/runlog.h).
 *
 * The table's true X-Y position is the plant's table positions of the first two axes,
 * relative to where the controller started each (the path's origin), mapped through
 * the machine's geometry that no sensor sees: X = (1 + e_x) x + s (1 + e_y) y,
 * Y = (1 + e_y) y, e the axes' scale_error_ppm and s [machine] squareness_urad
 * (scenario/scenario.h). The commanded path is the scenario's, planned as ctrld plans
 * it (traj_path_init). Its geometry is LinuxCNC's too (the program hil run writes from
 * it, motion/gcode.h), but not its timing: with LinuxCNC a circle's evaluation starts
 * where LinuxCNC's own reference (its ctrl channel: motor-pos-cmd) runs on the circle,
 * within 1 um of R, and the rest of a path is evaluated to the log's end.
 *
 *   contour error  the distance from the true position to the commanded path
 *                  (motion/path.h, path_distance), peak and RMS, over the motion (a
 *                  circle: over its evaluated part, the lead arcs left out);
 *   circle         each direction's evaluated circle (the samples from the moment the
 *                  reference enters the circle until the table has gone round 360
 *                  degrees: the lag takes it a little into the lead-out arc, which is
 *                  tangent to it) into the ISO 230-4 evaluation (contour/circle.h),
 *                  both directions into circ_pair (H, servo mismatch against
 *                  squareness), and the ballbar polar plot ballbar.png.
 *
 * summary.json gets flat keys (campaign/campaign.c lists them with their types):
 * contour.peak_um, contour.rms_um, and for a circle iso230.<dir>.* per direction
 * (cw, ccw) and the pair's and the diagnosis's iso230.* (docs/contour.md). */
#ifndef HIL_METRICS_XY_H
#define HIL_METRICS_XY_H

#include <stdbool.h>
#include <stdio.h>

#include <jansson.h>

#include "common/err.h"
#include "contour/circle.h"
#include "runlog/runlog.h"
#include "motion/path.h"
#include "scenario/scenario.h"

struct xy {
    bool have;                /* the run has a path of two axes */
    bool circle;
    double contour_peak_um, contour_rms_um;
    int ndirs;                /* circle: directions evaluated (1 or 2) */
    bool have_dir[2];         /* [0] cw, [1] ccw */
    struct circ_eval ev[2];
    struct circ_result res[2];
    bool have_pair;
    struct circ_pair_result pair;
    /* accumulated frame by frame (xy_frame) */
    struct path path;
    double frame_s, start_s, end_s, revolutions;
    int64_t k0;               /* the tick whose references are the path's origin */
    bool have_start;
    double start[2];
    double ex, ey, sq;        /* the geometry: scale errors, squareness */
    bool by_ref;              /* the circle found by the controller's reference (LinuxCNC) */
    double radius_m;
    double ref_last[2];
    bool have_ref_last;
    struct {
        bool on, done;
        double last_deg, turned_deg;
    } col[2];
    int cur;                  /* the direction being collected, -1 none */
    double peak, sum2;
    size_t n;
    bool failed;              /* a sample was refused: e says why */
    struct hb_err err;
};

/* Sets up the evaluation of a run of scenario s. Returns 0 (x->have false when the
 * scenario has no path of two axes), -EINVAL, -ENOMEM. */
int xy_init(struct xy *x, const struct scenario *s, struct hb_err *e);

/* Frame k: the first two axes' plant states and controller messages. */
void xy_frame(struct xy *x, int64_t k, const hil_state_t *const st[2],
              const hil_ctrl_t *const ct[2]);

/* Evaluates what the frames gave. Returns 0, -EINVAL (a circle too short to evaluate, a
 * sample refused: the message says why), -ENOMEM. */
int xy_finish(struct xy *x, struct hb_err *e);

/* xy_init, the frames of a run's log (runlog/runlog.h), xy_finish. Returns as those, and
 * -EINVAL when the log lacks the second axis's data. */
int xy_eval(struct xy *x, const struct scenario *s, const struct runlog *l, struct hb_err *e);

/* Adds the keys to summary.json's object. Returns 0 or -ENOMEM. */
int xy_json(const struct xy *x, json_t *jo);

/* The lines of hil run's printed summary. */
void xy_print(const struct xy *x, FILE *f);

/* The ballbar polar plot, DIR/ballbar.png (and its data): 0, -ENOENT (no gnuplot), or
 * another negative errno with a message. */
int xy_plot(const struct xy *x, const char *dir, struct hb_err *e);

void xy_free(struct xy *x);

#endif
