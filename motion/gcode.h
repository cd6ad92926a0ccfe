/* gcode: a path (motion/path.h) as an RS274NGC program, so that another CNC's
 * interpreter and planner (LinuxCNC's) run the test ctrld's NCK runs: the same
 * geometry, piece by piece, at the same feed.
 *
 *   circle  G2 (CW) or G3 (CCW) for the lead-in semicircle, the full circle (P: its
 *           revolutions) and the lead-out semicircle, centres as I J offsets;
 *   line    one G1;
 *   square  one G1 a side, in G61 (exact path: it stops at every corner, as the
 *           path's exact stop does).
 *
 * What the other CNC makes of it is its own: its planner's acceleration and its
 * blending are its configuration's, not the path's accel_mps2 (the evaluation of a
 * circle windows it by the reference, metrics/xy.h). Dwells are left out, each named in
 * a comment: LinuxCNC's task times a G4 by the wall clock, so under a bench in
 * lockstep its length in bench time would depend on the host's load; the moves of a
 * path are rest to rest anyway (a circle's runs meet at the centre reversing, a
 * square's sides at a corner in G61). Pure text: writes nothing but out. */
#ifndef HIL_MOTION_GCODE_H
#define HIL_MOTION_GCODE_H

#include <stddef.h>

#include "common/err.h"
#include "motion/path.h"

/* The program of p, its positions offset by origin_m (the path's start_m is where the
 * axes rest; origin_m[k] + that is the machine's coordinate), in mm, axis k called
 * letters[k] ("XY"); title goes into the first comment (no parentheses in it).
 * Returns the length written (without the NUL), or -ENOSPC (out too small) or -EINVAL
 * (a letter that is not an axis word of RS274NGC) with a message. */
int path_gcode(const struct path *p, const double origin_m[], const char *letters,
               const char *title, char *out, size_t len, struct hb_err *e);

#endif
