/* faultlcm: faultd's receiver for manual fault commands on LCM, beside the pure logic of
 * faultd/faultcmd.h.
 *
 * A thread of its own subscribes to hil.<instance>.fault (hil_faultcmd_t, sent by hil
 * scope), normalises each command and appends it to the command log the tick loop takes
 * commands from (faultcmd_log_push); commands that do not make sense (an unknown kind, a
 * value that is not a number) are counted and dropped, so they never reach run.lcm. The
 * thread touches nothing but the log and its counters; the tick loop never waits for it.
 * A command therefore acts at the first tick that starts after it was received.
 *
 *     struct faultlcm L;
 *     if (faultlcm_start(&L, url, "hil", 10000, log, &e) < 0)
 *         fprintf(stderr, "faultd: warning: %s\n", e.msg);   // runs without
 *     ...
 *     faultlcm_stop(&L);
 */
#ifndef HIL_FAULTD_FAULTLCM_H
#define HIL_FAULTD_FAULTLCM_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#include "common/err.h"
#include "faultd/faultcmd.h"

struct faultlcm {
    void *lcm; /* lcm_t */
    void *sub; /* hil_faultcmd_t_subscription_t, unsubscribed before lcm_destroy */
    pthread_t thread;
    bool running;
    atomic_int quit;
    int wake_fd; /* an eventfd: faultlcm_stop wakes the thread's poll through it */
    struct faultcmd_log *log;
    uint32_t frame_hz;
    char channel[96];
    atomic_ullong received, refused, full;
};

/* The channel manual fault commands of an instance travel on: "hil.<instance>.fault". */
void faultlcm_channel(char *buf, size_t len, const char *instance);

/* Opens url (NULL: $LCM_DEFAULT_URL, else LCM's default) and starts the thread. Returns
 * 0, or -EIO (the URL did not open) or -errno of pthread_create, with a message. */
int faultlcm_start(struct faultlcm *l, const char *url, const char *instance,
                   uint32_t frame_hz, struct faultcmd_log *log, struct hil_err *e);

/* Stops the thread and closes LCM (nothing when it was not started). */
void faultlcm_stop(struct faultlcm *l);

#endif
