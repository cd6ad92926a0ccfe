/* rigidd's stage: a rigid mass with viscous friction in place of plantd (stage.c). */
#ifndef HIL_EXAMPLES_RIGIDD_STAGE_H
#define HIL_EXAMPLES_RIGIDD_STAGE_H

#include <errno.h>

#include "node/stage.h"

struct rigid_stage {
    struct {
        double x, v;
    } st; /* checkpointed */
    double m, k_u, mu, motor_res, scale_res, dt;
    int substeps, in, out;
};

extern const struct stage_ops rigid_stage_ops;

#endif
