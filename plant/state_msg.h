/* state_msg: the state message of a plant frame, for plantd and the in-process loop
 * alike (their logs then carry the same fields by construction). Header-only: the
 * plant library itself knows nothing of the message types. */
#ifndef HIL_PLANT_STATE_MSG_H
#define HIL_PLANT_STATE_MSG_H

#include "msg/msg.h"
#include "plant/plant.h"

static inline hil_state_t plant_state_msg(int64_t tick, const struct plant_out *o)
{
    return (hil_state_t){
        .tick = tick,
        .x_table_m = o->x_table_m,
        .x_motor_m = o->x_motor_m,
        .v_mps = o->v_mps,
        .a_mps2 = o->a_mps2,
        .f_drive_n = o->f_drive_n,
        .f_friction_n = o->f_friction_n,
        .defl_m = o->defl_m,
        .motor_counts = o->motor_counts,
        .scale_counts = o->scale_counts,
        .flags = o->flags & PLANT_FLAG_STATE_MASK,
    };
}

#endif
