/* Drivers not built yet: they say so when opened. */
#include <errno.h>

#include "iod/driver.h"

static int not_yet(struct iod_driver *d, struct hil_err *e)
{
    return hil_err_set(e, -ENOSYS, "iod: the %s driver is not built yet", d->ops->name);
}

const struct iod_driver_ops iod_driver_socketcan = {.name = "socketcan", .open = not_yet};
const struct iod_driver_ops iod_driver_lcm = {.name = "lcm", .open = not_yet};
