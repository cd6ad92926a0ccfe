/* faultlcm: manual fault commands on LCM, faultd's receiver and what senders share,
 * beside the command itself (msg/faultmsg.h); faultd/faultcmd.h applies it.
 *
 * LCM reaches every local user (msg/auth.h), and a fault command moves the axis, so a
 * command counts only when it is the bench's owner's: it carries a MAC under the run's
 * key (the clock's, shm_clock_key; only the bench's user can read the clock) and a seq
 * above every seq faultd accepted in the run. A command with another MAC (someone
 * else's, another run's, a forgery) or a seq not above the last (a copy of a genuine
 * one) is dropped, counted and said in faultd's log, and never reaches run.lcm; it
 * gets no answer. Senders take the seq from CLOCK_REALTIME in ns (faultlcm_next_seq),
 * so two of them (hil fault, hil scope) stay above each other's.
 *
 * Every command that passes gets faultd's answer on hil.<instance>.fault.ack
 * (hil_faultack_t, signed the same way): taken as sent, taken but changed (a delay is
 * whole frames of the bench's rate within the delay line; the text says what), or
 * refused (a value that is not a finite number, an unknown kind or channel, a full
 * command log), with faultd's words. Taken commands go to the command log the tick
 * loop takes them from (faultcmd_log_push) and act at the first tick that starts after
 * they came. The thread touches nothing but the log and its counters; the tick loop
 * never waits for it.
 *
 *     struct faultlcm L;
 *     if (faultlcm_start(&L, url, "hil", 10000, key, log, &e) < 0)
 *         fprintf(stderr, "faultd: warning: %s\n", e.msg);   // runs without
 *     ...
 *     faultlcm_stop(&L);
 */
#ifndef HIL_MSG_FAULTLCM_H
#define HIL_MSG_FAULTLCM_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#include "common/err.h"
#include "msg/faultmsg.h"
#include "hil_faultack_t.h"
#include "hil_faultcmd_t.h"
#include "msg/auth.h"

enum { FAULTACK_TAKEN = 0, FAULTACK_CHANGED = 1, FAULTACK_REFUSED = 2 };

struct faultlcm {
    void *lcm; /* lcm_t */
    void *sub; /* hil_faultcmd_t_subscription_t, unsubscribed before lcm_destroy */
    pthread_t thread;
    bool running;
    atomic_int quit;
    int wake_fd; /* an eventfd: faultlcm_stop wakes the thread's poll through it */
    struct faultcmd_log *log;
    struct auth auth;
    uint32_t frame_hz;
    char channel[96], ack_channel[104];
    atomic_ullong received, refused, full, unsigned_, replayed;
};

/* The channels of an instance: "hil.<instance>.fault" and "hil.<instance>.fault.ack". */
void faultlcm_channel(char *buf, size_t len, const char *instance);
void faultlcm_ack_channel(char *buf, size_t len, const char *instance);

/* The MACs (msg/auth.h) of a command (domain "hil.faultcmd.1": seq, kind, on, channel,
 * value) and of an answer ("hil.faultack.1": seq, status, value, text). sign fills
 * m->mac; verify tells whether m->mac is right. */
void faultlcm_sign_cmd(struct auth *a, hil_faultcmd_t *m);
bool faultlcm_verify_cmd(struct auth *a, const hil_faultcmd_t *m);
void faultlcm_sign_ack(struct auth *a, hil_faultack_t *m);
bool faultlcm_verify_ack(struct auth *a, const hil_faultack_t *m);

/* A sender's next seq: CLOCK_REALTIME in ns, and above last. */
int64_t faultlcm_next_seq(int64_t last);

/* Opens url (NULL: $LCM_DEFAULT_URL, else LCM's default) and starts the thread, which
 * takes commands signed with key. Returns 0, or -EIO (the URL did not open, no
 * HMAC in libcrypto) or -errno of pthread_create, with a message. */
int faultlcm_start(struct faultlcm *l, const char *url, const char *instance,
                   uint32_t frame_hz, const uint8_t key[AUTH_KEY_BYTES],
                   struct faultcmd_log *log, struct hb_err *e);

/* Stops the thread and closes LCM (nothing when it was not started). */
void faultlcm_stop(struct faultlcm *l);

#endif
