/* driver: the bench's I/O hardware behind a table of function pointers (as LCM puts
 * its transports behind a provider table). iod's main loop is the same for every
 * driver; only these functions differ. The interface is the electrical one of the
 * paper's Fig. 1: a command voltage (and drive enable) in, encoder counts out.
 *
 *   shmwire    the controller is ctrld on the same machine, through shared memory:
 *              the DAC voltage is sampled by an emulated ADC, the encoder lines are
 *              emulated counters (iod/ifmodel.h)
 *   socketcan  the bench is a CANopen-style servo drive on a CAN bus
 *   lcm        command and feedback as LCM messages over UDP multicast
 *
 * Each driver may keep a few bytes of state in iod's checkpoint (state_size), so a
 * restarted iod continues exactly (the emulated encoder counter, for instance).
 *
 * read_command: the command for frame k. Returns 0 (fresh), 1 (nothing fresh came in
 * time; the previous command is held), -ECANCELED (stop), other negative errno.
 * write_feedback: the encoder outputs of frame k (after faults). Returns 0 or -errno.
 */
#ifndef HIL_IOD_DRIVER_H
#define HIL_IOD_DRIVER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "common/err.h"
#include "msg/msg.h"
#include "node/node.h"
#include "node/stage.h"
#include "scenario/scenario.h"

struct iod_driver;

struct iod_driver_ops {
    const char *name;
    size_t state_size; /* bytes of checkpointed state (at most IOD_DRIVER_STATE_MAX) */
    int (*open)(struct iod_driver *d, struct hb_err *e);
    int (*read_command)(struct iod_driver *d, int64_t k, hil_cmd_t *cmd);
    int (*write_feedback)(struct iod_driver *d, int64_t k, const hil_fb_t *fb);
    void (*close)(struct iod_driver *d);
};

#define IOD_DRIVER_STATE_MAX 256

struct iod_driver {
    const struct iod_driver_ops *ops;
    const struct scenario *s;
    struct stage_io *io;                 /* the iod stage's ports (node/stage.h) */
    struct node *n;                      /* its node: NULL in loop/ (shmwire only) */
    int axis;                            /* the scenario's axis it serves (shmwire: any;
                                            the others the first only) */
    void *priv;                          /* the driver's own, not checkpointed */
    uint8_t state[IOD_DRIVER_STATE_MAX]; /* checkpointed with iod's state */
};

extern const struct iod_driver_ops iod_driver_shmwire;
extern const struct iod_driver_ops iod_driver_socketcan;
extern const struct iod_driver_ops iod_driver_lcm;

/* The driver of a scenario's [iod] driver. */
const struct iod_driver_ops *iod_driver_for(enum scen_driver d);

#endif
