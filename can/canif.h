/* canif: one SocketCAN CAN_RAW socket on one interface, the operating-system side of
 * the CAN drivers (iod/driver_socketcan.c on the bench, ctrld/driver_socketcan.c on
 * the master), kept apart from the protocol (can/canopen.h) as SOEM keeps its osal/.
 *
 * What the kernel does for us: the receive filters (CAN_RAW_FILTER) pass only the ids
 * a role can use, so a flood on other ids never reaches the process; every received
 * frame carries the kernel's receive timestamp (SO_TIMESTAMPNS, CLOCK_REALTIME) and
 * the count of frames dropped for a full receive queue (SO_RXQ_OVFL); frames this
 * socket sent itself can be received too (CAN_RAW_RECV_OWN_MSGS), flagged `own`, which
 * gives the master the bus time of its own SYNC.
 *
 * The interface going down is reported once by the kernel (ENETDOWN on a receive;
 * sends fail with ENETDOWN while it is down); coming back up is not reported, so a
 * driver polls canif_link() while it is down. An interface that is deleted and created
 * again (ENODEV) needs canif_reopen().
 *
 * Single-threaded: one owner calls everything. The socket is non-blocking; waits are
 * canif_wait() (poll with a nanosecond timeout, for realtime deadlines).
 *
 *     struct canif c;
 *     struct canif_filter f[] = {{0x000, 0x7FF}, {0x080, 0x7FF}, {1, 0x07F}};
 *     if (canif_open(&c, "vcan0", f, 3, false, &e) < 0) die(e.msg);
 *     struct canif_rx rx;
 *     while (canif_recv(&c, &rx) == 1) handle(&rx.f, rx.ts_ns);
 *     canif_send(&c, &frame);  canif_close(&c);
 */
#ifndef HIL_CAN_CANIF_H
#define HIL_CAN_CANIF_H

#include <stdbool.h>
#include <stdint.h>

#include "common/err.h"
#include "can/canopen.h"

#define CANIF_MAX_FILTERS 8

struct canif_filter {
    uint32_t id, mask; /* standard-frame id bits; a frame passes when (id & mask) match */
};

struct canif {
    int fd;
    int ifindex;
    char name[16];
    struct canif_filter filt[CANIF_MAX_FILTERS];
    int nfilt;
    bool recv_own;
    uint32_t ovfl_seen; /* the kernel's SO_RXQ_OVFL counter at the last receive */
    uint64_t dropped;   /* frames the kernel dropped because our receive queue was full */
};

struct canif_rx {
    struct canopen_frame f;
    int64_t ts_ns; /* kernel receive timestamp, CLOCK_REALTIME [ns] (0: none) */
    bool own;      /* sent by this socket (looped back with CAN_RAW_RECV_OWN_MSGS) */
    bool error;    /* a CAN error frame (never passed by our filters; counted) */
};

/* Opens a CAN_RAW socket bound to interface name with filters f[0..n). Returns 0, or
 * -EAFNOSUPPORT (this kernel has no SocketCAN), -ENODEV (no such interface), another
 * negative errno; e says which and what to do. */
int canif_open(struct canif *c, const char *name, const struct canif_filter *f, int n,
               bool recv_own, struct hb_err *e);

/* Receives one frame without waiting. Returns 1 (rx filled), 0 (nothing queued),
 * -ENETDOWN (the interface went down: reported once), -ENODEV (it is gone), other
 * negative errno. */
int canif_recv(struct canif *c, struct canif_rx *rx);

/* Sends one frame. Returns 0, -ENETDOWN (interface down), -ENODEV, -ENOBUFS (transmit
 * queue full after a short retry), other negative errno. */
int canif_send(struct canif *c, const struct canopen_frame *f);

/* Waits until a frame (or an error) is queued or timeout_ns passes (0: no wait).
 * Returns 1 (something to receive), 0 (timeout), -EINTR (a signal). */
int canif_wait(struct canif *c, int64_t timeout_ns);

/* The interface's state: 1 up, 0 down, -ENODEV gone. */
int canif_link(struct canif *c);

/* Closes and opens again on the same name and filters (after -ENODEV). Returns as
 * canif_open. */
int canif_reopen(struct canif *c, struct hb_err *e);

void canif_close(struct canif *c);

#endif
