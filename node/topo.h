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
#define TOPO_DATA_CAPACITY 4096
#define TOPO_EVENT_CAPACITY 1024

struct topo_ring {
    const char *name;     /* segment suffix: /hil.<instance>.<name> */
    enum hil_msg_kind kind; /* its message type */
    const char *producer;
    const char *readers[TOPO_MAX_READERS]; /* NULL-terminated */
    bool logged;          /* logd records it */
    unsigned capacity;
};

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

const struct topo_ring *topo_ring_by_name(const char *name);

/* The slot size of a ring of this kind. */
size_t topo_slot_size(enum hil_msg_kind kind);

#endif
