/* figures: the run's figures so far, for logd's live telemetry (hil_figures_t on
 * hil.<instance>.figures; hil scope shows them while the run goes on).
 *
 * The numbers are summary.json's (metrics/metrics.h), fed every state and controller frame
 * logd records, not the decimated telemetry: the figures of the last tick are the
 * summary's (fe peak and RMS, table error peak, killed). The struct is plain data, so
 * logd keeps it in its checkpoint and a restarted logd goes on with the same numbers.
 * Realtime frames a tap lost are missing from both alike.
 *
 *     struct figures fg;
 *     figures_init(&fg, &scenario);
 *     ... for every recorded message: figures_feed(&fg, kind, msg);
 *     hil_figures_t out; figures_fill(&fg, &out);   // plus the clock's fields
 */
#ifndef HIL_LOGD_FIGURES_H
#define HIL_LOGD_FIGURES_H

#include <stdbool.h>

#include "metrics/metrics.h"
#include "hil_figures_t.h"
#include "msg/msg.h"

struct figures {
    struct metrics m;
    hil_state_t st; /* the state of the latest tick, waiting for its ctrl */
    bool have_st;
};

void figures_init(struct figures *f, const struct scenario *s);

/* A recorded message: state and ctrl frames of the same tick are counted together
 * (logd writes a tick's state before its ctrl); other kinds are ignored. */
void figures_feed(struct figures *f, enum hil_msg_kind kind, const void *msg);

/* The metrics fields of out (tick, fe_*, table_err_peak_um, killed, kill_time_s); the
 * caller fills in the run's fields (end_tick, run_id, frame_hz, mode, overruns,
 * lost_samples). */
void figures_fill(const struct figures *f, hil_figures_t *out);

#endif
