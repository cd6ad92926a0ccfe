/* live: what hil scope keeps of a bench's telemetry and what it says to each page, as
 * logic without sockets (scope/server.c does the network around it).
 *
 * In: logd's telemetry on LCM (live_lcm takes a channel and its bytes): the decimated
 * state and ctrl messages of the same ticks (one sample per such tick), for the first
 * axis (hil.<i>.state, .ctrl) and for a further axis NAME of a bench of two
 * (hil.<i>.NAME.state, .NAME.ctrl, NAME one of x, y, z: docs/architecture.md, "Axes"),
 * every event, and the run's figures (logd/figures.h). Out: per page, one JSON text
 * message with everything new since its last one (live_client_next):
 *
 *     {"t":"d","run":{...}?,"s":[[tick,x_ref_m,x_motor_m,x_table_m,fe_m,u_v,f_drive_n,bits],...],
 *      "axis2":"y"?,"s2":[[tick,x_ref_m,x_motor_m,x_table_m,fe_m,u_v,f_drive_n,bits],...]?,
 *      "ev":[{"tick":..,"code":..,"on":..,"value":..,"source":"..","text":".."}],
 *      "fig":{...}?,"skipped":N?}
 *
 * SI units as in the msg/ types; bits = the state's HIL_STATE_* flags | 256 (drive enabled)
 * | 512 (loop killed); a field the tick's ctrl would have given is null when only the
 * state came. "run" comes first for a run the page has not seen: {"n": a counter,
 * "frame_hz", "end_tick", "mode", "run_id" (a string: 64 bits)}, as far as known.
 * "s2" is the further axis's samples, rows as in "s", at the same ticks (logd
 * decimates both alike), with "axis2" its name; a one-axis bench sends neither, so
 * its messages are what they are without a second axis.
 *
 * Memory is fixed: the last LIVE_SAMPLES samples of each axis and LIVE_EVENTS events
 * of the current run (at the default 50 Hz telemetry, 2.7 minutes); a page that
 * connects during a run gets that history first, one that falls further behind skips
 * ahead and is told how many samples it missed. A new run (either axis's ticks start
 * again, or the figures carry a new run id) starts empty. Single-threaded: all calls
 * from the server's thread.
 *
 * The page's commands (live_parse_fault): {"t":"fault","kind":"delay","on":true,
 * "value":2.5,"channel":"scale","id":7}, value in the page's units (delay ms, noise
 * sigma um, dropout p, saturation V), channel optional; converted to a faultd command
 * in SI (faultd/faultcmd.h) and checked against what faultd would have to clip.
 *
 *     static struct live L; live_init(&L, "hil");
 *     live_lcm(&L, "hil.hil.state", data, n); ... (or live_state(&L, &st), live_ctrl(&L, &c))
 *     struct live_client c = {0};
 *     if (live_client_next(&L, &c, &buf) == 1) send(buf.p, buf.n);
 */
#ifndef HIL_SCOPE_LIVE_H
#define HIL_SCOPE_LIVE_H

#include <stdbool.h>
#include <stdint.h>

#include "msg/faultmsg.h"
#include "hil_figures_t.h"
#include "msg/msg.h"
#include "scope/json.h"

#define LIVE_SAMPLES 8192
#define LIVE_EVENTS 1024
#define LIVE_MSG_SAMPLES 2048 /* samples in one message at most */
#define LIVE_MSG_EVENTS 256
/* The first axis and one further: a path drives two (motion/path.h, MOTION_MAX_AXES). */
#define LIVE_AXES 2

struct live_sample {
    int64_t tick;
    double x_ref_m, x_motor_m, x_table_m, fe_m, u_v, f_drive_n;
    int32_t bits;
    bool have_ctrl;
};

/* One axis's samples of the current run. */
struct live_axis {
    char name[8]; /* a further axis's name ("y"); "" for the first, and until one came */
    bool have_st;
    hil_state_t st; /* waiting for its tick's ctrl */
    int64_t last_tick;
    uint64_t ns; /* samples so far this run; number i is at s[i % LIVE_SAMPLES] */
    struct live_sample s[LIVE_SAMPLES];
};

struct live {
    char instance[64];
    uint64_t run;  /* runs seen; a page that saw another value gets the run header */
    int64_t run_id; /* from the figures; 0: not known yet */
    bool have_fig;
    hil_figures_t fig;
    uint64_t fig_seq; /* figures received this run */
    struct live_axis ax[LIVE_AXES]; /* the first axis, the further one */
    uint64_t nev; /* events so far this run; number i is at ev[i % LIVE_EVENTS] */
    hil_event_t ev[LIVE_EVENTS];
    uint64_t received; /* telemetry messages, all runs */
};

struct live_client {
    uint64_t run;
    uint64_t next_s[LIVE_AXES], next_ev, fig_seq;
    uint64_t skipped; /* samples and events it missed by falling behind, not told yet */
};

void live_init(struct live *l, const char *instance);

/* Telemetry in: a message of LCM channel channel (hil.<instance>.WHAT or
 * hil.<instance>.NAME.WHAT), decoded by its name. Returns 1 when it was taken (pages
 * may have something new), 0 for a channel that is not this bench's telemetry or a
 * further axis while another one is this run's (the scope shows two axes), -EINVAL for
 * bytes that do not decode. */
int live_lcm(struct live *l, const char *channel, const void *data, size_t n);

/* The same, decoded: axis 0 is the first axis; axis 1 a further one named name (it
 * becomes this run's second axis, or is refused with 0 when another one is). */
void live_state(struct live *l, const hil_state_t *m);
void live_ctrl(struct live *l, const hil_ctrl_t *m);
int live_axis_state(struct live *l, const char *name, const hil_state_t *m);
int live_axis_ctrl(struct live *l, const char *name, const hil_ctrl_t *m);
void live_event(struct live *l, const hil_event_t *m);
void live_figures(struct live *l, const hil_figures_t *m);

/* Whether c has something new. */
bool live_client_pending(const struct live *l, const struct live_client *c);

/* Writes c's next message into out (reset first) and advances c. Returns 1, 0 when
 * there is nothing new, or -ENOMEM. */
int live_client_next(const struct live *l, struct live_client *c, struct jbuf *out);

/* A page's fault command. Returns 0 with *c in SI (faultd normalises it) and *id (-1
 * when the page gave none), or -EINVAL with a message for the page in err. frame_hz
 * (0: not known) bounds the delay to faultd's delay line. */
int live_parse_fault(const struct jflat *o, uint32_t frame_hz, struct faultcmd *c, long *id,
                     char *err, size_t errlen);

#endif
