/* loop: the whole bench in one process, without rings or daemons.
 *
 * The same per-frame code the daemons run, called in the order of the hot path:
 *   ctrl_step (ctrld) -> ifmodel_adc (iod) -> faults_cmd (faultd) -> plant_frame
 *   (plantd, once per axis) -> faults_fb (faultd) -> ifmodel_encoders (iod) -> next
 *   frame's ctrl_step
 * with the shmwire driver's semantics. A lockstep bench run and a loop run of the
 * same scenario therefore give identical messages, frame for frame, which the
 * end-to-end tests check; the benchmark uses it as the no-ring baseline, the
 * calibration and the discrepancy workflow's data generator use it because it is
 * fast.
 *
 *     struct loop_hooks h = { .frame = on_frame, .event = on_event, .arg = &acc };
 *     if (loop_run(&scenario, &h, &e) < 0) die(e.msg);
 */
#ifndef HIL_LOOP_LOOP_H
#define HIL_LOOP_LOOP_H

#include <stdint.h>

#include "common/err.h"
#include "msg/msg.h"
#include "scenario/scenario.h"

/* The frame's messages where the loop keeps them: valid during the frame hook only. */
struct loop_frame {
    const hil_cmd_t *cmd;     /* the first axis's messages */
    const hil_drive_t *drive;
    const hil_state_t *state;
    const hil_fb_t *fb;
    const hil_ctrl_t *ctrl;
    /* every axis's plant state and controller message (axis 0: state and ctrl) */
    int naxes;
    const hil_state_t *axis_state[SCEN_MAX_AXES];
    const hil_ctrl_t *axis_ctrl[SCEN_MAX_AXES];
};

struct loop_hooks {
    /* Called after every frame (may be NULL). Return non-zero to stop early. */
    int (*frame)(void *arg, const struct loop_frame *f);
    /* Called for every event (may be NULL). */
    void (*event)(void *arg, const hil_event_t *ev);
    void *arg;
};

/* Runs the scenario's ticks. Returns the number of frames run, or negative errno. */
int64_t loop_run(const struct scenario *s, const struct loop_hooks *h, struct hb_err *e);

#endif
