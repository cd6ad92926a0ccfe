#include "node/topo.h"

#include <string.h>

const char *const topo_daemons[] = {"logd", "plantd", "faultd", "iod", "ctrld"};
const int topo_ndaemons = 5;

const char *const topo_controllers[] = {"ctrld", "linuxcnc"};
const int topo_ncontrollers = 2;

#define DATA TOPO_DATA_CAPACITY
#define EVCAP TOPO_EVENT_CAPACITY

const struct topo_ring topo_rings[] = {
    {"cmd", HIL_MSG_CMD, "iod", {"faultd", NULL}, true, DATA},
    {"drive", HIL_MSG_DRIVE, "faultd", {"plantd", NULL}, true, DATA},
    {"state", HIL_MSG_STATE, "plantd", {"faultd", NULL}, true, DATA},
    {"fb", HIL_MSG_FB, "faultd", {"iod", NULL}, true, DATA},
    /* What the controller saw and did: ctrld's loops, or LinuxCNC's commanded position,
     * following error and enable as its HAL component reads them. */
    {"ctrl", HIL_MSG_CTRL, "ctrld", {NULL}, true, DATA},
    /* The simulated wire between the controller and the bench's I/O (shmwire):
     * the DAC's command and the encoder lines. Not logged: ctrl carries the DAC
     * voltage ctrld wrote and the position it read from the lines, cmd what the
     * ADC sampled (and with the other drivers these rings stay empty). */
    {"wire.dac", HIL_MSG_CMD, "ctrld", {"iod", NULL}, false, DATA},
    {"wire.enc", HIL_MSG_FB, "iod", {"ctrld", "linuxcnc", NULL}, false, DATA},
    {"ev.hil", HIL_MSG_EVENT, "hil", {NULL}, true, EVCAP},
    {"ev.plantd", HIL_MSG_EVENT, "plantd", {NULL}, true, EVCAP},
    {"ev.faultd", HIL_MSG_EVENT, "faultd", {NULL}, true, EVCAP},
    {"ev.iod", HIL_MSG_EVENT, "iod", {NULL}, true, EVCAP},
    {"ev.ctrld", HIL_MSG_EVENT, "ctrld", {NULL}, true, EVCAP},
    {"ev.linuxcnc", HIL_MSG_EVENT, "linuxcnc", {NULL}, true, EVCAP},
    {"ev.logd", HIL_MSG_EVENT, "logd", {NULL}, true, EVCAP},
};
const int topo_nrings = (int)(sizeof topo_rings / sizeof topo_rings[0]);

const struct topo_ring *topo_ring_by_name(const char *name)
{
    for (int i = 0; i < topo_nrings; i++)
        if (!strcmp(topo_rings[i].name, name))
            return &topo_rings[i];
    return NULL;
}

bool topo_is_controller(const char *name)
{
    for (int i = 0; i < topo_ncontrollers; i++)
        if (!strcmp(topo_controllers[i], name))
            return true;
    return false;
}

size_t topo_slot_size(enum hil_msg_kind kind)
{
    /* Slots are whole 8-byte words (the ring copies words). */
    return (hil_msg_types[kind].size + 7) / 8 * 8;
}
