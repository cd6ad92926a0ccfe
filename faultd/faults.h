/* faults: fault and delay injection on both paths of the hot loop (faultd).
 *
 * Command path (cmd -> drive): collision (the drive produces no force: the paper's
 * "driving current set to zero", Fig. 7a) and saturation (the drive's output limited
 * to +-limit_v).
 * Feedback path (state -> fb), per channel (motor encoder, linear scale, or both):
 *   encoder_loss  the encoder signals are zero, so the controller's counter receives
 *                 no edges and stops (Fig. 7b); edges lost stay lost after it ends
 *   delay         the channel is delayed by delay_ms, a whole number of frames
 *                 (Fig. 10: the separate detector's signal, the default channel)
 *   noise         Gaussian noise of sigma_m on the position, in counts
 *   dropout       each frame's sample lost with probability p: the last one repeats
 *   stuck         the reading stays at its value when the fault starts
 * Every fault has a start and an end (ticks); each switch on or off is an event.
 * Beside the scenario's faults there is one manual slot per kind, switched at any
 * tick by faultd/faultcmd.h (hil scope's buttons); the paths apply both alike, the
 * scenario's first, in their order, then the manual slots in kind order.
 *
 * The delay line keeps the last FAULTS_DELAY_FRAMES frames of both channels at all
 * times, so a delay that switches on outputs what the sensor read delay_ms earlier.
 * It is indexed by tick (slot k mod FAULTS_DELAY_FRAMES) and lives in memory the
 * caller provides: faultd puts it in shared memory outside its checkpoint, because
 * writing slot k is idempotent (a restarted faultd writes the same value again) and
 * 64 KiB need not be copied every frame. The rest of the state is plain data for the
 * checkpoint; noise and dropouts are drawn from (seed, tick), so a restarted faultd
 * continues bit-identically.
 */
#ifndef HIL_FAULTD_FAULTS_H
#define HIL_FAULTD_FAULTS_H

#include <stdbool.h>
#include <stdint.h>

#include "msg/msg.h"
#include "scenario/scenario.h"

#define FAULTS_DELAY_FRAMES (SCEN_DELAY_MAX_FRAMES + 1)
#define FAULTS_KINDS 7 /* the kinds of enum scen_fault_kind */

/* One fault as the paths apply it: a [fault.NAME] section or a manual slot. Plain
 * data (manual slots live in the checkpoint). */
struct faults_act {
    int32_t kind;         /* enum scen_fault_kind */
    int32_t channel;      /* enum scen_channel: which feedback channels it acts on */
    double value;         /* the kind's number: sigma_m, p or limit_v; delay in s */
    int64_t start;        /* first tick it acts on (stuck freezes the value there) */
    int64_t delay_frames; /* delay */
};

struct faults_state {
    uint32_t active;          /* bit i: fault i active on the last frame */
    int32_t have_prev;
    int64_t offset[2];        /* counts lost to encoder loss, per channel */
    int64_t frozen[2];        /* value held by encoder loss / stuck */
    int64_t prev_out[2];      /* the last output (dropout repeats it) */
    int64_t prev_in[2];       /* the last input (encoder loss counts what it misses) */
    uint32_t manual_on;       /* bit kind: that manual slot is on */
    int32_t pad_;
    struct faults_act manual[FAULTS_KINDS];
    uint64_t cmd_next;        /* faultcmd: the next entry of its command log to take */
};

struct faults {
    int n;
    struct scen_fault f[SCEN_MAX_FAULTS];
    int64_t start[SCEN_MAX_FAULTS], end[SCEN_MAX_FAULTS];
    struct faults_act act[SCEN_MAX_FAULTS]; /* f[i] as the paths apply it */
    uint32_t frame_hz;
    double res_m[2]; /* metres per count: motor, scale (for noise) */
    uint64_t seed;
    int64_t (*line)[2]; /* FAULTS_DELAY_FRAMES slots, the caller's memory */
    struct faults_state s;
};

/* A switch on or off, for the event ring. */
struct faults_event {
    int index;
    bool on;
    double value;
    char text[96];
};

/* line: FAULTS_DELAY_FRAMES * 2 int64 (FAULTS_LINE_BYTES), kept by the caller for the
 * whole run. Returns 0, or -EINVAL when a delay is longer than the delay line holds. */
int faults_init(struct faults *f, const struct scenario *s, int64_t (*line)[2],
                struct hb_err *e);
#define FAULTS_LINE_BYTES (FAULTS_DELAY_FRAMES * 2 * sizeof(int64_t))

/* The same for axis `axis` of the scenario: its [fault.NAME] sections (axis = NAME),
 * its encoders. faults_init is axis 0's. */
int faults_init_axis(struct faults *f, const struct scenario *s, int axis, int64_t (*line)[2],
                     struct hb_err *e);

/* Which faults switch on or off at tick k (call once per tick, before the paths).
 * Returns how many entries of ev it filled (at most max). */
int faults_update(struct faults *f, int64_t k, struct faults_event *ev, int max);

/* Command path of tick k. */
void faults_cmd(const struct faults *f, int64_t k, const hil_cmd_t *in, hil_drive_t *out);

/* Feedback path of tick k. */
void faults_fb(struct faults *f, int64_t k, const hil_state_t *in, hil_fb_t *out);

/* Which faults act (what faults_update and the manual commands switch). A stage
 * that runs the command path of several frames before their feedback path keeps
 * each frame's switches and puts them back before that frame's faults_fb, so that
 * the feedback of frame k sees the faults of frame k. Only the manual slots that are
 * on are kept and put back: faults_fb reads no other. The slots that are off keep
 * what the last put-back left there, so a stage that put back a frame with a manual
 * slot on restores all slots of the batch's end afterwards (faultd/stage.c). */
struct faults_switches {
    uint32_t active, manual_on;
    struct faults_act manual[FAULTS_KINDS]; /* those of the bits of manual_on */
};
void faults_switches_get(const struct faults *f, struct faults_switches *out);
void faults_switches_set(struct faults *f, const struct faults_switches *in);

#endif
