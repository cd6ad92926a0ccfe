/* topo: which rings a bench has, who produces and who reads each one.
 *
 * The supervisor (hil run, or a test) creates every segment of an instance from
 * this table before it starts a daemon, reserving each reader's record so that no
 * sample is published before its readers can hold it. Daemons attach by the same
 * names. One table, so the two sides cannot disagree.
 *
 *     hot path for frame k:  ctrld -> wire.dac -> iod -> cmd -> faultd -> drive ->
 *     plantd -> state -> faultd -> fb -> iod -> wire.enc -> ctrld (frame k+1)
 *
 * The controller's place (the head: wire.dac, ctrl, wire.enc) is taken by ctrld or by
 * an external controller that joins the bench in its stead (linuxcnc: LinuxCNC's HAL
 * component, linuxcnc/hilbench.c). Each has its own name, so its clock record, its
 * checkpoint and the source of its events say which one ran; the table lists both
 * as readers of wire.enc and inst_create reserves only the instance's controller
 * (inst_spec.controller).
 *
 * Several axes (docs/architecture.md, "Axes"): every ring of the hot path and plantd's
 * event ring is one per axis (per_axis). The first axis's keep the names above, so a
 * one-axis bench is the same bench; axis NAME's are "NAME.cmd", "NAME.drive", ...,
 * "ev.plantd.NAME", and their plant stage is the participant "plantd.NAME" (its own
 * process, `plantd --axis NAME`). faultd, iod and the controller serve every axis:
 * they are readers and producers of each axis's rings. struct topo is one bench's
 * list, built from its axes; the table below is the rings of one axis.
 *
 * logd reads every data ring and every event ring: as a reader in lockstep mode
 * (the log is complete and deterministic; a full ring holds the producer back),
 * as a tap in realtime mode (never waited for; losses are counted and logged).
 */
#ifndef HIL_NODE_TOPO_H
#define HIL_NODE_TOPO_H

#include <stdbool.h>
#include <stddef.h>

#include "common/err.h"
#include "msg/msg.h"

#define TOPO_MAX_READERS 4
#define TOPO_MAX_AXES 3
#define TOPO_MAX_RINGS 40
#define TOPO_NAME_MAX 32
#define TOPO_DATA_CAPACITY 4096
#define TOPO_EVENT_CAPACITY 1024

struct topo_ring {
    const char *name;     /* segment suffix: /hil.<instance>.<name> */
    enum hil_msg_kind kind; /* its message type */
    const char *producer;
    const char *readers[TOPO_MAX_READERS]; /* NULL-terminated */
    bool logged;          /* logd records it */
    unsigned capacity;
    bool per_axis;        /* one per axis (the hot path, plantd's events) */
};

/* A ring of one bench: the table's ring for one axis. */
struct topo_perf_ring {
    char name[TOPO_NAME_MAX];     /* segment suffix */
    const struct topo_ring *t;
    int axis;                     /* 0 for the rings that are not per axis */
    char producer[TOPO_NAME_MAX];
    char readers[TOPO_MAX_READERS][TOPO_NAME_MAX];
    int nreaders;
};

struct topo {
    int naxes;
    char axis[TOPO_MAX_AXES][8];
    struct topo_perf_ring r[TOPO_MAX_RINGS];
    int nr;
    char daemons[TOPO_MAX_AXES + 5][TOPO_NAME_MAX]; /* in start order */
    int ndaemons;
};

/* The bench of naxes axes called names[0..naxes) (names NULL: one axis, "x"). */
void topo_init(struct topo *t, int naxes, const char (*names)[8]);

/* The bench of a scenario's axes (struct scenario, scenario/scenario.h). */
struct scenario;
void topo_of_scenario(struct topo *t, const struct scenario *s);

/* The name of ring base (a per_axis ring of the table: "drive", "ev.plantd") for axis
 * number i called axis, and of daemon base ("plantd"). */
void topo_ring_name(int i, const char *axis, const char *base, char *out, size_t len);
void topo_daemon_name(int i, const char *axis, const char *base, char *out, size_t len);

/* Daemons, in the order hil starts them (consumers before producers). */
extern const char *const topo_daemons[];
extern const int topo_ndaemons;

/* The programs that may take the controller's place, ctrld first (the default). */
extern const char *const topo_controllers[];
extern const int topo_ncontrollers;

/* Whether name is one of topo_controllers. */
bool topo_is_controller(const char *name);

/* Every ring of a bench (data rings, the shmwire lines, one event ring per daemon
 * and one for the supervisor, "ev.<daemon>"). */
extern const struct topo_ring topo_rings[];
extern const int topo_nrings;

/* The table's ring of a ring name of any bench ("drive", "y.drive", "ev.plantd.y"),
 * or NULL. */
const struct topo_ring *topo_ring_by_name(const char *name);

/* The slot size of a ring of this kind. */
size_t topo_slot_size(enum hil_msg_kind kind);

#endif
