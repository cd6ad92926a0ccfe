#include "iod/driver.h"

const struct iod_driver_ops *iod_driver_for(enum scen_driver d)
{
    switch (d) {
    case SCEN_DRV_SHMWIRE:
        return &iod_driver_shmwire;
    case SCEN_DRV_SOCKETCAN:
        return &iod_driver_socketcan;
    case SCEN_DRV_LCM:
        return &iod_driver_lcm;
    }
    return NULL;
}
