/* iod stage: the bench's I/O between the controller and the simulated axis, as a
 * stage (node/stage.h).
 *
 * Path 0, the command: the driver reads the controller's command (the paper's ADC)
 * and the stage publishes it on `cmd`, with an event when the drive enable changes.
 * Path 1, the feedback: it reads `fb` (after faultd) and the driver outputs it to the
 * controller (the paper's encoder interface). The hardware is behind the driver
 * table of iod/driver.h; the ADC sample of frame k never depends on the encoder
 * output of frame k-1, which is what lets a batch run path by path. */
#ifndef HIL_IOD_STAGE_H
#define HIL_IOD_STAGE_H

#include "iod/driver.h"
#include "node/stage.h"

struct iod_stage {
    /* Set before init: the driver (iod_driver_for: the scenario's). */
    const struct iod_driver_ops *drv;
    /* The stage's own. */
    struct iod_driver d;
    struct {
        uint8_t drv[IOD_DRIVER_STATE_MAX];
        uint64_t held;
        int32_t enabled;
        int32_t pad_;
    } st; /* checkpointed */
    int out_cmd, in_fb;
};

extern const struct stage_ops iod_stage_ops;

#endif
