/* Drivers not built yet: they say so when opened. */
#include <errno.h>

#include "ctrld/driver.h"

static int not_yet(struct ctrl_driver *d, struct hil_err *e)
{
    return hil_err_set(e, -ENOSYS, "ctrld: the %s driver is not built yet", d->ops->name);
}

const struct ctrl_driver_ops ctrl_driver_socketcan = {.name = "socketcan", .open = not_yet};
const struct ctrl_driver_ops ctrl_driver_lcm = {.name = "lcm", .open = not_yet};
