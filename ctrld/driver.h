/* driver: the controller's side of the I/O, behind a table of function pointers
 * (the mirror of iod/driver.h): the DAC it writes its command to and the encoder
 * interface it reads positions from.
 *
 * read_feedback(k): the counters as they were at the end of frame k-1. Returns 0
 * (fresh), 1 (realtime: nothing new, the last reading), -EAGAIN (none yet, e.g. k = 0),
 * -ECANCELED (stop), other negative errno.
 * write_command(k): the command for frame k. Returns 0 or negative errno.
 */
#ifndef HIL_CTRLD_DRIVER_H
#define HIL_CTRLD_DRIVER_H

#include <stdbool.h>
#include <stdint.h>

#include "ctrld/ctrl.h"
#include "node/node.h"
#include "node/stage.h"
#include "scenario/scenario.h"

struct ctrl_driver;

struct ctrl_driver_ops {
    const char *name;
    int (*open)(struct ctrl_driver *d, struct hb_err *e);
    int (*read_feedback)(struct ctrl_driver *d, int64_t k, struct ctrl_fb *fb);
    int (*write_command)(struct ctrl_driver *d, int64_t k, double u_v, bool enable);
    void (*close)(struct ctrl_driver *d);
};

struct ctrl_driver {
    const struct ctrl_driver_ops *ops;
    const struct scenario *s;
    struct stage_io *io; /* the controller stage's ports (node/stage.h) */
    struct node *n;      /* its node: NULL in loop/ (shmwire only) */
    int axis;            /* the scenario's axis it serves (shmwire: any; the others the
                            first only) */
    void *priv;
};

extern const struct ctrl_driver_ops ctrl_driver_shmwire;
extern const struct ctrl_driver_ops ctrl_driver_socketcan;
extern const struct ctrl_driver_ops ctrl_driver_lcm;

const struct ctrl_driver_ops *ctrl_driver_for(enum scen_driver d);

#endif
