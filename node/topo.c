#include "node/topo.h"

#include <stdio.h>
#include <string.h>

#include "scenario/scenario.h"

const char *const topo_daemons[] = {"logd", "plantd", "faultd", "iod", "ctrld"};
const int topo_ndaemons = 5;

const char *const topo_controllers[] = {"ctrld", "linuxcnc"};
const int topo_ncontrollers = 2;

#define DATA TOPO_DATA_CAPACITY
#define EVCAP TOPO_EVENT_CAPACITY

const struct topo_ring topo_rings[] = {
    {"cmd", HIL_MSG_CMD, "iod", {"faultd", NULL}, true, DATA, true},
    {"drive", HIL_MSG_DRIVE, "faultd", {"plantd", NULL}, true, DATA, true},
    {"state", HIL_MSG_STATE, "plantd", {"faultd", NULL}, true, DATA, true},
    {"fb", HIL_MSG_FB, "faultd", {"iod", NULL}, true, DATA, true},
    /* What the controller saw and did: ctrld's loops, or LinuxCNC's commanded position,
     * following error and enable as its HAL component reads them. */
    {"ctrl", HIL_MSG_CTRL, "ctrld", {NULL}, true, DATA, true},
    /* The simulated wire between the controller and the bench's I/O (shmwire):
     * the DAC's command and the encoder lines. Not logged: ctrl carries the DAC
     * voltage ctrld wrote and the position it read from the lines, cmd what the
     * ADC sampled (and with the other drivers these rings stay empty). */
    {"wire.dac", HIL_MSG_CMD, "ctrld", {"iod", NULL}, false, DATA, true},
    {"wire.enc", HIL_MSG_FB, "iod", {"ctrld", "linuxcnc", NULL}, false, DATA, true},
    {"ev.hil", HIL_MSG_EVENT, "hil", {NULL}, true, EVCAP, false},
    {"ev.plantd", HIL_MSG_EVENT, "plantd", {NULL}, true, EVCAP, true},
    {"ev.faultd", HIL_MSG_EVENT, "faultd", {NULL}, true, EVCAP, false},
    {"ev.iod", HIL_MSG_EVENT, "iod", {NULL}, true, EVCAP, false},
    {"ev.ctrld", HIL_MSG_EVENT, "ctrld", {NULL}, true, EVCAP, false},
    {"ev.linuxcnc", HIL_MSG_EVENT, "linuxcnc", {NULL}, true, EVCAP, false},
    {"ev.logd", HIL_MSG_EVENT, "logd", {NULL}, true, EVCAP, false},
};
const int topo_nrings = (int)(sizeof topo_rings / sizeof topo_rings[0]);

static const struct topo_ring *table_ring(const char *name)
{
    for (int i = 0; i < topo_nrings; i++)
        if (!strcmp(topo_rings[i].name, name))
            return &topo_rings[i];
    return NULL;
}

/* An axis's name: one letter of SCEN_AXIS_NAMES. */
static bool axis_name(const char *s, size_t n)
{
    return n == 1 && strchr(SCEN_AXIS_NAMES, s[0]) && s[0];
}

const struct topo_ring *topo_ring_by_name(const char *name)
{
    const struct topo_ring *t = table_ring(name);
    if (t)
        return t;
    const char *dot = strchr(name, '.');
    if (dot && axis_name(name, (size_t)(dot - name)) && (t = table_ring(dot + 1)) &&
        t->per_axis && strncmp(t->name, "ev.", 3))
        return t;
    /* ev.<daemon>.<axis> */
    const char *last = strrchr(name, '.');
    if (last && !strncmp(name, "ev.", 3) && axis_name(last + 1, strlen(last + 1))) {
        char base[TOPO_NAME_MAX];
        snprintf(base, sizeof base, "%.*s", (int)(last - name), name);
        if ((t = table_ring(base)) && t->per_axis)
            return t;
    }
    return NULL;
}

void topo_ring_name(int i, const char *axis, const char *base, char *out, size_t len)
{
    if (i == 0)
        snprintf(out, len, "%s", base);
    else if (!strncmp(base, "ev.", 3))
        snprintf(out, len, "%s.%s", base, axis);
    else
        snprintf(out, len, "%s.%s", axis, base);
}

void topo_daemon_name(int i, const char *axis, const char *base, char *out, size_t len)
{
    if (i == 0)
        snprintf(out, len, "%s", base);
    else
        snprintf(out, len, "%s.%s", base, axis);
}

/* Whether daemon d runs once per axis. */
static bool per_axis_daemon(const char *d)
{
    return !strcmp(d, "plantd");
}

void topo_init(struct topo *t, int naxes, const char (*names)[8])
{
    memset(t, 0, sizeof *t);
    t->naxes = naxes < 1 ? 1 : naxes > TOPO_MAX_AXES ? TOPO_MAX_AXES : naxes;
    for (int i = 0; i < t->naxes; i++)
        snprintf(t->axis[i], sizeof t->axis[i], "%s", names ? names[i] : "x");
    /* The table's order, axis after axis for the per-axis rings: logd records them in
     * this order, and axis 0's come where the one-axis bench has them. */
    for (int k = 0; k < topo_nrings; k++) {
        const struct topo_ring *tr = &topo_rings[k];
        for (int i = 0; i < (tr->per_axis ? t->naxes : 1) && t->nr < TOPO_MAX_RINGS; i++) {
            struct topo_perf_ring *r = &t->r[t->nr++];
            char axis[8];
            memcpy(axis, t->axis[i], sizeof axis);
            r->t = tr;
            r->axis = i;
            topo_ring_name(i, axis, tr->name, r->name, sizeof r->name);
            const char *p = tr->producer;
            if (per_axis_daemon(p))
                topo_daemon_name(i, axis, p, r->producer, sizeof r->producer);
            else
                snprintf(r->producer, sizeof r->producer, "%s", p);
            for (int j = 0; j < TOPO_MAX_READERS && tr->readers[j]; j++) {
                const char *d = tr->readers[j];
                if (per_axis_daemon(d))
                    topo_daemon_name(i, axis, d, r->readers[j], sizeof r->readers[j]);
                else
                    snprintf(r->readers[j], sizeof r->readers[j], "%s", d);
                r->nreaders++;
            }
        }
    }
    for (int k = 0; k < topo_ndaemons; k++)
        for (int i = 0; i < (per_axis_daemon(topo_daemons[k]) ? t->naxes : 1); i++) {
            char axis[8], d[TOPO_NAME_MAX];
            memcpy(axis, t->axis[i], sizeof axis);
            topo_daemon_name(i, axis, topo_daemons[k], d, sizeof d);
            memcpy(t->daemons[t->ndaemons++], d, sizeof d);
        }
}

void topo_of_scenario(struct topo *t, const struct scenario *s)
{
    char names[TOPO_MAX_AXES][8];
    int n = scenario_naxes(s) > TOPO_MAX_AXES ? TOPO_MAX_AXES : scenario_naxes(s);
    for (int i = 0; i < n; i++)
        snprintf(names[i], sizeof names[i], "%s", s->axes[i].name[0] ? s->axes[i].name : "x");
    topo_init(t, n, names);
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
