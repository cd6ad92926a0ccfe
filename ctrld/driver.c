#include <errno.h>

#include "ctrld/driver.h"

const struct ctrl_driver_ops *ctrl_driver_for(enum scen_driver d)
{
    switch (d) {
    case SCEN_DRV_SHMWIRE:
        return &ctrl_driver_shmwire;
    case SCEN_DRV_SOCKETCAN:
        return &ctrl_driver_socketcan;
    case SCEN_DRV_LCM:
        return &ctrl_driver_lcm;
    }
    return NULL;
}
