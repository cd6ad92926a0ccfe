/* ctrl: the reference motion controller (stands in for the paper's Delta Tau
 * Clipper): the NCK trajectory (motion/traj.h) and the MCU's cascaded loops.
 *
 *   position loop   v_cmd = kp (x_ref - x_fb) + kvff v_ref                      [m/s]
 *   velocity loop   u     = kv (v_cmd - v_fb) + kv ki int(v_cmd - v_fb) dt
 *                           + kaff a_ref, limited to +-u_max_v (the DAC)          [V]
 * x_fb is the motor encoder (loop = semi) or the linear scale (loop = full); v_fb is
 * always the motor encoder differentiated over the servo period (paper Fig. 8). The
 * loops run every servo_frames frames; the output is held in between. Above the
 * following-error limit the controller kills the loop as a commercial one does:
 * command 0 V, drive disabled, for the rest of the run.
 *
 * Timing: at frame k the controller reads the encoder counters as they were at the
 * end of frame k-1 and writes the command the bench's ADC samples for frame k. The
 * first frame has no feedback yet: the controller enables the drive at the first
 * frame that has, taking the measured position as the trajectory's start.
 *
 * State is plain data (struct ctrl_state) for ctrld's checkpoint. Deterministic.
 *
 *     struct ctrl c;
 *     ctrl_init(&c, &scenario, &e);
 *     for each frame k: ctrl_step(&c, k, have_fb ? &fb : NULL, &out);
 */
#ifndef HIL_CTRLD_CTRL_H
#define HIL_CTRLD_CTRL_H

#include <stdbool.h>
#include <stdint.h>

#include "motion/traj.h"
#include "motion/path.h"
#include "msg/msg.h"
#include "scenario/scenario.h"

/* The encoder counters as the controller's interface reads them. */
struct ctrl_fb {
    int64_t motor_counts; /* motor encoder, motor_counts_per_rev per revolution */
    int64_t scale_counts; /* linear scale at the interface's resolution ([iod] enc_res_m) */
    int32_t flags;
};

struct ctrl_state {
    int32_t started;  /* a first feedback was seen, the drive enabled */
    int32_t killed;   /* following-error limit tripped */
    int64_t kill_tick;
    double x_start;   /* trajectory origin: the position at start */
    double integ;     /* velocity-loop integral of the velocity error [m] */
    double v_filt;    /* filtered velocity feedback */
    double last_motor_m; /* motor position at the previous servo cycle */
    double u_v;       /* output held between servo cycles */
    double fe_m;      /* following error at the last servo cycle */
    double pos_fb_m, vel_fb_mps;
    double x_ref, v_ref, a_ref;
};

struct ctrl {
    struct scen_ctrl cfg;
    struct traj traj;
    double frame_s;
    double motor_res_m; /* metres (table-equivalent) per motor count */
    double scale_res_m; /* metres per scale count at the interface */
    double servo_s;     /* the servo cycle: servo_frames * frame_s */
    double vel_al;      /* the velocity filter's weight dt / (vel_filter_s + dt) */
    struct ctrl_state s;
};

struct ctrl_out {
    double u_v;
    bool enable;
    bool killed_now; /* the limit tripped on this frame */
    hil_ctrl_t *msg; /* the caller's: where ctrl_step writes what the controller saw and
                        did, for the ctrl ring (every field; the padding is left alone) */
};

int ctrl_init(struct ctrl *c, const struct scenario *s, struct hb_err *e);

/* Axis `axis` of the scenario: its gains, encoders and start. ctrl_init is axis 0's. */
int ctrl_init_axis(struct ctrl *c, const struct scenario *s, int axis, struct hb_err *e);

/* One frame. fb is NULL when no feedback has arrived yet. */
void ctrl_step(struct ctrl *c, int64_t k, const struct ctrl_fb *fb, struct ctrl_out *out);

/* One frame on a reference from outside (an interpolated path, motion/path.h): dx is
 * the position relative to where the axis started, v and a its derivatives. */
void ctrl_step_ref(struct ctrl *c, int64_t k, const struct ctrl_fb *fb, double dx, double v,
                   double a, struct ctrl_out *out);

/* Kills the loop at frame k as its own limit would (another axis's tripped: a machine
 * stops all its axes). From the next frame on. */
void ctrl_kill(struct ctrl *c, int64_t k);


/* Whether ctrl_step of frame k reads fb: on a servo frame, and until the first
 * feedback has come. On any other frame fb = NULL gives the same result, which is
 * what lets the bench hand the controller a servo cycle at a time (the loop's
 * lookahead, docs/architecture.md). */
static inline bool ctrl_needs_feedback(const struct ctrl *c, int64_t k)
{
    return !c->s.started || k % c->cfg.servo_frames == 0;
}

/* The text of the kill event of a frame whose out.killed_now is set: one text for
 * ctrld and the in-process loop. */
void ctrl_kill_text(const struct ctrl *c, const struct ctrl_out *out, char *text, size_t len);

#endif
