/* traj: the reference trajectory of the NCK (numerical control kernel) part of the
 * reference controller: step, reciprocal motion with a trapezoidal velocity profile,
 * or sine, as a pure function of time, so the controller's checkpoint needs only the
 * start position.
 *
 *     struct traj t;
 *     traj_init(&t, &scenario.motion, x_start_m);
 *     traj_eval(&t, t_s, &x, &v, &a);
 */
#ifndef HIL_MOTION_TRAJ_H
#define HIL_MOTION_TRAJ_H

#include "scenario/scenario.h"

struct traj {
    struct scen_motion m;
    double x0;       /* start position [m] */
    double a;        /* reciprocal: acceleration V / Ta */
    double t_move;   /* reciprocal: duration of one move */
    double t_const;  /* reciprocal: constant-velocity part of a move */
};

void traj_init(struct traj *t, const struct scen_motion *m, double x0_m);

/* Reference position, velocity and acceleration at time t_s (bench time). */
void traj_eval(const struct traj *t, double t_s, double *x, double *v, double *a);

/* When the motion is over (reciprocal: after the last dwell; step: at the step;
 * sine and none: never, +inf). */
double traj_end_s(const struct traj *t);

/* The scenario's path of several axes ([motion] profile circle, line or square) as the
 * NCK interpolates it (motion/path.h), relative to where the axes start (start_m = 0):
 * ctrld runs it, the metrics plan the same path to know which samples are the
 * evaluated circle, and LinuxCNC gets it as G-code. Returns 0 or -EINVAL. */
struct path;
struct hb_err;
int traj_path_init(struct path *p, const struct scenario *s, struct hb_err *e);

#endif
