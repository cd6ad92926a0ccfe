/* fault stage: fault and delay injection on both paths of the loop (faultd/faults.h)
 * as a stage (node/stage.h).
 *
 * Path 0, the command path: the fault switches of each frame (the scenario's
 * [fault.NAME] sections, a replay script, manual commands from the command log;
 * each switch an event), then cmd -> faults -> drive. Path 1, the feedback path:
 * state -> faults -> fb, with the switches of that frame (faults_switches), since
 * path 0 has already switched the rest of the batch. The delay line and the manual
 * command log live in scratch memory (stage_scratch): writing them is idempotent per
 * tick, so a restart does not need them in the checkpoint.
 *
 * With several axes each has its channel (struct fault_axis): its rings (node/topo.h),
 * its [fault.NAME] sections (axis = NAME), its delay line. The manual commands (hil
 * fault, the scope, a replay script) act on the first axis. */
#ifndef HIL_FAULTD_STAGE_H
#define HIL_FAULTD_STAGE_H

#include "faultd/faultcmd.h"
#include "faultd/faults.h"
#include "node/stage.h"
#include "shm/clock.h"

/* One axis's channel: its rings, its faults, its delay line. */
struct fault_axis {
    struct faults f;
    struct faults_switches *sw; /* per frame of a batch */
    int in_cmd, in_state, out_drive, out_fb;
};

struct fault_stage {
    /* Set before init: a script of manual fault commands to apply (NULL: none). */
    const char *manual;
    /* The stage's own. */
    int naxes;
    struct fault_axis ax[SCEN_MAX_AXES];
    /* Checkpointed: each axis's f.s, the first axis's first (a one-axis bench's
     * checkpoint is that one's). */
    struct faults_state ck[SCEN_MAX_AXES];
    struct faultcmd_script script;  /* manual commands act on the first axis */
    struct faultcmd_log *cmds; /* manual commands (msg/faultlcm.h writes them) */
    uint8_t key[SHM_CLOCK_KEY_BYTES]; /* the run's (shm_clock_key): what they are signed with */
    bool have_key;
    /* the first axis's manual slots (the only ones manual commands switch) */
    uint32_t batch_manual;      /* manual slots on in some frame of the batch */
    struct faults_act manual_end[FAULTS_KINDS]; /* the slots at the batch's end */
};

extern const struct stage_ops fault_stage_ops;

#endif
