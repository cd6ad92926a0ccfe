/* metrics: the numbers of summary.json, accumulated frame by frame, so the same
 * code serves a bench run (read back from run.lcm) and an in-process run.
 *
 * Windows: following-error statistics run from the motion's start to its end (the
 * end of the last dwell of a reciprocal motion; the end of the run otherwise) and
 * stop at a kill. A G-code program (LinuxCNC) has no start known in advance: homing
 * and start-up take the wall time they take, and task times a G4 dwell by the wall
 * clock. Its window is per move: from the tick the commanded position starts to move
 * to settle_s after it stops (or to the next move, if that starts first). A move is
 * found from the controller's commanded position, for every profile (moves[] in the
 * JSON), so ctrld and LinuxCNC can be compared move by move: a move is the command
 * moving in one direction (a reversal starts the next one, as at an exact stop).
 * Keys (docs/architecture.md, "hil run"): fe_peak_um, fe_rms_um (the
 * controller's following error), bench_fe_peak_um, bench_fe_rms_um (the bench's own:
 * the commanded position minus the plant's true motor position in the semi-closed
 * loop, its true table position in the full-closed one, in the same windows),
 * table_err_peak_um (reference minus the true table
 * position), step.rise_ms (10 to 90 %), step.overshoot_pct, step.settle_ms (2 % band,
 * from the step; all on the controller's position feedback), killed, kill_time_s,
 * fe_at_kill_um (the following error that tripped the limit: the window's statistics
 * stop before it), travel_after_fault_mm (largest excursion of
 * the table from where it was when the first fault started), overruns,
 * lost_samples, ticks.
 */
#ifndef HIL_METRICS_METRICS_H
#define HIL_METRICS_METRICS_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include <jansson.h>

#include "motion/traj.h"
#include "msg/msg.h"
#include "scenario/scenario.h"

#define METRICS_MAX_MOVES 32

/* One commanded move: the ticks it moves and its window, and its figures. */
struct metrics_move {
    int64_t start, stop;      /* first and last tick the command moved */
    double fe_peak, fe_sq;    /* the controller's following error in its window */
    double bfe_peak, bfe_sq;  /* the bench's */
    int64_t n;
};

struct metrics {
    /* set up */
    double frame_s;
    int64_t win_lo, win_hi; /* ticks of the following-error window */
    bool per_move;          /* the window is the moves' (a G-code program) */
    bool full_loop;         /* the bench's figure on the table (full-closed) */
    int64_t servo_ticks;    /* the command changes once a servo cycle */
    int64_t settle_ticks;   /* a move's window goes on this long after it stops */
    enum scen_profile profile;
    double step_m;
    int64_t step_tick;
    /* accumulated */
    int64_t ticks;
    double fe_peak, fe_sq;
    int64_t fe_n;
    double bfe_peak, bfe_sq; /* the bench's own following error */
    /* moves of the commanded position */
    struct metrics_move moves[METRICS_MAX_MOVES];
    int nmoves;              /* recorded (at most METRICS_MAX_MOVES) */
    int64_t moves_total;     /* found */
    bool moving, have_ref;
    double last_ref;
    int last_dir;            /* the direction of the command's last step, +-1 */
    int64_t last_change;     /* tick the command last moved */
    int64_t last_stop;       /* the last tick of the latest move (while it moves: now) */
    double table_err_peak;
    bool killed;
    int64_t kill_tick;
    double fe_at_kill;  /* the controller's following error in the frame it killed the loop */
    int64_t fault_tick; /* first fault switched on, -1 none */
    double x_at_fault, travel_after_fault;
    double last_x; /* table position of the latest frame */
    bool have_last;
    /* step response, on the controller's position feedback */
    bool have_x0;
    double x0, target;
    int64_t t10, t90, last_out;
    double peak_excess;
    uint64_t overruns, lost_samples;
    uint64_t restarts;
};

void metrics_init(struct metrics *m, const struct scenario *s);

/* One frame: its state and the controller's view (ctrl may be NULL when the
 * controller is not ours). */
void metrics_frame(struct metrics *m, const hil_state_t *st, const hil_ctrl_t *ctrl);

/* An event; those of tick k must come before frame k's metrics_frame. */
void metrics_event(struct metrics *m, const hil_event_t *ev);

/* The values as summary.json has them. */
double metrics_fe_peak_um(const struct metrics *m);
double metrics_fe_rms_um(const struct metrics *m);
double metrics_bench_fe_peak_um(const struct metrics *m);
double metrics_bench_fe_rms_um(const struct metrics *m);
double metrics_rise_ms(const struct metrics *m);
double metrics_overshoot_pct(const struct metrics *m);
double metrics_settle_ms(const struct metrics *m);

/* summary.json's object (jansson; NaN values as null, counts as integers, killed as a
 * boolean), for the caller to add its own keys to and dump. NULL when out of memory. */
json_t *metrics_json(const struct metrics *m);

/* Writes o as summary.json has it (indented, keys in insertion order, 9 significant
 * digits) and a newline. Returns 0 or -EIO. */
int metrics_dump_json(const json_t *o, FILE *f);

#endif
