/* ctlport: the controller's side of the bench for a controller that is not ours.
 *
 * A real controller keeps its own loop: LinuxCNC's servo thread calls its HAL
 * functions once per servo period and never hands its loop to anyone. ctlport lets
 * such a controller take ctrld's place (node/topo.h) from inside its own cycle: it
 * joins the bench's clock as the controller participant, reads the encoder lines
 * (wire.enc), writes the DAC command (wire.dac) and what the controller saw (ctrl),
 * and raises its events (ev.<name>). linuxcnc/hilbench.c, LinuxCNC's HAL component
 * of the bench, is its user; tests/test_ctlport.c drives it as LinuxCNC would.
 *
 * Axes: one controller serves every axis of the bench (node/topo.h "Several axes"),
 * as one LinuxCNC drives every joint of a machine in one servo thread: a period reads
 * each axis's encoder lines and writes each axis's command, and the axes share the
 * drive enable, the trip and the run's end.
 *
 * One servo period of the controller is one call of ctlport_begin and one of
 * ctlport_end, from one thread:
 *   begin  the bench's encoder lines as the previous servo cycle left them;
 *   end    the command for this cycle, and what the controller saw.
 * So the controller sees the previous cycle's feedback, as ctrld does (ctrld/ctrl.h)
 * and as a hostmot2 card's read and write functions give it.
 *
 * Lockstep: every servo period of the controller is one batch of the clock (the
 * servo cycle: shm/clock.h "Batches"). begin waits until the bench grants the next
 * batch and its feedback is there; end publishes the command for every frame of the
 * batch and commits. The controller then runs in bench time: it never sees the bench
 * late, whatever the host's load. Its period must be the bench's servo cycle.
 * Realtime: the controller keeps its own timer, the bench its own; begin never waits.
 * It takes the newest encoder sample, end writes the command at the frame due now
 * (iod samples the newest command at every frame, as an ADC samples a line), and the
 * exchange is measured against the bench's servo-cycle grid (struct ctlport_stats).
 *
 * The run ends when the controller says so (ctlport_request_end: its program ended)
 * and a tail of bench time later (the table's coasting after a trip is recorded), or
 * at the run's end_tick, or when the bench stops. After that begin returns
 * CTLPORT_OVER for good and the controller holds its outputs.
 *
 *     struct ctlport p;
 *     ctlport_open(&p, &(struct ctlport_cfg){.instance = "hil", .name = "linuxcnc"}, &e);
 *     each servo period:
 *         if (ctlport_begin(&p, period_ns, &in) == CTLPORT_RUN) {
 *             ... the controller's servo functions, from in.motor_counts ...
 *             ctlport_end(&p, &out);
 *         }
 *     ctlport_close(&p);
 */
#ifndef HIL_CTLPORT_CTLPORT_H
#define HIL_CTLPORT_CTLPORT_H

#include <signal.h>
#include <stdbool.h>
#include <stdint.h>

#include "common/err.h"
#include "node/topo.h"
#include "msg/msg.h"
#include "node/node.h"

/* What begin says of this servo period. */
enum {
    CTLPORT_RUN = 0,     /* a bench cycle to work on: call ctlport_end */
    CTLPORT_WAIT = 1,    /* realtime: the bench has not started, or this period fell in a
                            cycle that already has its command: nothing to do */
    CTLPORT_OVER = 2,    /* the run is over (ended, or the bench stopped): hold outputs */
};

/* Why the run ended, for the controller (its fault output) and the log. */
enum ctlport_end_why {
    CTLPORT_END_NONE = 0,
    CTLPORT_END_CONTROLLER, /* ctlport_request_end: the controller's word */
    CTLPORT_END_TICKS,      /* the bench reached its end_tick first */
    CTLPORT_END_STOPPED,    /* the bench was stopped (hil ended it, or it is gone) */
};

#define CTLPORT_MAX_AXES TOPO_MAX_AXES

struct ctlport_cfg {
    const char *instance;
    const char *name;   /* its clock participant, checkpoint and event ring: "linuxcnc" */
    int naxes;          /* the bench's axes, in its order (0: one) */
    const char *axes[CTLPORT_MAX_AXES]; /* their names ("x", "y"; NULL: "x" for the first) */
    enum shm_wait_kind wait;
    int64_t spin_ns;    /* spin-futex: poll this long before sleeping (0: 200 us) */
    const volatile sig_atomic_t *stop; /* ends every wait when set (may be NULL) */
};

/* The realtime exchange between the controller's period and the bench's servo cycle,
 * counted by the controller's side. Phase: where in the bench cycle the controller's
 * period starts (0 .. cycle). With one clock under both (CLOCK_MONOTONIC) and equal
 * periods it stays put; a drift shows as a slope (drift_ppm). */
#define CTLPORT_PHASE_BINS 100
#define CTLPORT_PERIOD_BINS 200
struct ctlport_stats {
    uint64_t periods;        /* servo periods of the controller while the bench ran */
    uint64_t exchanges;      /* periods that read feedback and delivered a command */
    uint64_t skipped;        /* periods that found their frame commanded already: nothing
                                delivered (two periods in one frame) */
    uint64_t fb_stale;       /* exchanges whose feedback was not newer than the last one's */
    uint64_t fb_late;        /* exchanges whose feedback was more than one bench cycle old */
    uint64_t cycles;         /* bench servo cycles from the first exchange to the last */
    uint64_t cycles_no_cmd;  /* bench cycles in which no command arrived */
    uint64_t cmd_doubled;    /* exchanges whose command came in a cycle that had one */
    uint64_t phase_hist[CTLPORT_PHASE_BINS]; /* bins of cycle / CTLPORT_PHASE_BINS */
    double phase_cos, phase_sin;  /* the phase as an angle, summed (its circular mean) */
    double phase_n, phase_t, phase_p, phase_tt, phase_tp; /* unwrapped phase against time */
    int64_t first_ns, last_ns;  /* CLOCK_MONOTONIC of the first and the latest period */
    int64_t period_max_ns;      /* the longest time between two periods */
    uint64_t period_hist[CTLPORT_PERIOD_BINS]; /* in 1/20 of the nominal period, to 10x */
    int64_t nominal_ns;         /* the controller's period */
    int64_t cycle_ns;           /* the bench's servo cycle */
};

/* The controller's state between periods: what the checkpoint keeps. */
struct ctlport_state {
    int64_t next;            /* lockstep: the first tick of the next batch */
    int64_t last_tick;       /* the last tick published, -1 none */
    int64_t last_fb_tick;    /* the tick of the newest feedback read, -1 none */
    int64_t end_at;          /* the tick after which the controller wants the end, -1 */
    int32_t ended;           /* enum ctlport_end_why, once over */
    int32_t enabled;         /* the drive enable of the last period */
    int32_t tripped;         /* the controller's following-error trip was seen */
    int32_t end_told;        /* the clock was told of the end (shm_clock_end_at) */
    int64_t trip_tick;
    hil_fb_t fb[CTLPORT_MAX_AXES]; /* the newest feedback of each axis */
    struct ctlport_stats st;
};

struct ctlport {
    struct node n;
    int naxes;
    struct node_in enc[CTLPORT_MAX_AXES];
    struct node_out dac[CTLPORT_MAX_AXES], ctrl[CTLPORT_MAX_AXES];
    struct ctlport_state s;
    int64_t first, last;     /* the batch of this period (begin .. end) */
    int64_t period_ns;       /* the controller's, from begin */
    bool lockstep;
    bool open;
};

/* One period in: the bench's encoder lines, axis by axis. */
struct ctlport_in {
    struct {
        int64_t motor_counts, scale_counts;
        int32_t flags;      /* hil_fb_t.flags */
    } ax[CTLPORT_MAX_AXES];
    bool have_fb;           /* false before the first feedback (the run's first cycle) */
    int64_t fb_tick;        /* the frame the feedback is the end of */
    int64_t tick;           /* the first bench tick of this period */
    double bench_s;         /* bench time at that tick */
};

/* One period out: the command and what the controller saw (SI units). */
struct ctlport_out {
    bool enable;            /* the drive enable line, every axis's */
    struct {
        double u_v;         /* the DAC voltage */
        double x_ref_m, v_ref_mps, a_ref_mps2; /* its commanded position, velocity,
                                                  acceleration */
        double pos_fb_m, vel_fb_mps;           /* the feedback its loops used */
        double fe_m;        /* its own following error */
        bool tripped;       /* its following-error limit tripped (latched here: the trip
                               of one axis is the run's) */
    } ax[CTLPORT_MAX_AXES];
    const char *trip_text;  /* what it says of the trip (may be NULL) */
};

/* Joins the bench of cfg->instance as cfg->name: attaches the clock, opens each axis's
 * wire.dac and ctrl and ev.<name> as producer and each axis's wire.enc as reader,
 * creates its checkpoint (a bench without one of the axes: -ENOENT naming its ring). Call
 * from the thread that will call begin and end, or before that thread starts. Returns
 * 0, or negative errno with a message (no such bench: -ENOENT naming the clock). */
int ctlport_open(struct ctlport *p, const struct ctlport_cfg *cfg, struct hb_err *e);

/* A servo period starts; period_ns is the controller's. Lockstep: waits for the next
 * batch and the feedback of the frame before it (up to deadline_ns: -ETIMEDOUT, call
 * again; SHM_DEADLINE_NONE: no limit). Returns CTLPORT_RUN (in filled), CTLPORT_WAIT,
 * CTLPORT_OVER, or negative errno (-ERANGE: a lockstep period that is not the bench's
 * servo cycle; -EPROTO: the encoder ring skipped a tick, a broken producer;
 * -ETIMEDOUT). */
int ctlport_begin(struct ctlport *p, int64_t period_ns, int64_t deadline_ns,
                  struct ctlport_in *in);

/* The period's command, after a CTLPORT_RUN: published for every frame of the batch
 * (lockstep) or at the frame due now (realtime), committed. A new trip raises a
 * HIL_EV_KILL event; the end the controller asked for takes effect here. */
void ctlport_end(struct ctlport *p, const struct ctlport_out *out);

/* The controller's word: its program ended (why: a line for the log). The run ends
 * tail_s of bench time later, at the end of that servo cycle (realtime: of the cycle
 * the bench's clock is in when it hears of it). Takes effect at the next ctlport_end. */
void ctlport_request_end(struct ctlport *p, double tail_s, const char *why);

/* Why the run is over (CTLPORT_END_NONE while it runs). */
enum ctlport_end_why ctlport_ended(const struct ctlport *p);

/* Bench time [s] of the latest period's tick (0 before the start). */
double ctlport_bench_s(const struct ctlport *p);

/* Leaves the bench: detaches everything (the checkpoint stays until the instance is
 * removed). */
void ctlport_close(struct ctlport *p);

/* The committed state of participant name of a running or finished (not yet removed)
 * instance, for the supervisor's report: 1 (filled), 0 (none committed), or negative
 * errno with a message. */
int ctlport_peek(const char *instance, const char *name, struct ctlport_state *out,
                 struct hb_err *e);

/* Figures of st (NaN where nothing was measured). */
struct ctlport_figures {
    /* The phase is circular (a period that starts just before the cycle's start is
     * next to one just after it): its circular mean, and how far from it the periods
     * start, as the median and the 99th percentile of the wrapped distance. */
    double phase_mean_us, phase_dev_p50_us, phase_dev_p99_us;
    double drift_ppm;          /* slope of the unwrapped phase */
    double period_p99_us, period_max_us; /* the controller's period as it came */
    double cycles_no_cmd_share; /* of the bench cycles, those with no command */
    double fb_late_share, fb_stale_share; /* of the exchanges */
};
void ctlport_figures_of(const struct ctlport_stats *st, struct ctlport_figures *f);

#endif
