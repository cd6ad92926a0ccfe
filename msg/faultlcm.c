#include "msg/faultlcm.h"

#include <errno.h>
#include <lcm/lcm.h>
#include <math.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <time.h>
#include <unistd.h>

void faultlcm_channel(char *buf, size_t len, const char *instance)
{
    snprintf(buf, len, "hil.%s.fault", instance);
}

void faultlcm_ack_channel(char *buf, size_t len, const char *instance)
{
    snprintf(buf, len, "hil.%s.fault.ack", instance);
}

static void cmd_fields(struct auth_msg *am, const hil_faultcmd_t *m)
{
    auth_begin(am, "hil.faultcmd.1");
    auth_put_i64(am, m->seq);
    auth_put_i64(am, m->kind);
    auth_put_i64(am, m->on);
    auth_put_i64(am, m->channel);
    auth_put_f64(am, m->value);
}

static void ack_fields(struct auth_msg *am, const hil_faultack_t *m)
{
    auth_begin(am, "hil.faultack.1");
    auth_put_i64(am, m->seq);
    auth_put_i64(am, m->status);
    auth_put_f64(am, m->value);
    auth_put_str(am, m->text ? m->text : "");
}

void faultlcm_sign_cmd(struct auth *a, hil_faultcmd_t *m)
{
    struct auth_msg am;
    cmd_fields(&am, m);
    auth_sign(a, &am, (uint8_t *)m->mac);
}

bool faultlcm_verify_cmd(struct auth *a, const hil_faultcmd_t *m)
{
    struct auth_msg am;
    cmd_fields(&am, m);
    return auth_verify(a, &am, (const uint8_t *)m->mac);
}

void faultlcm_sign_ack(struct auth *a, hil_faultack_t *m)
{
    struct auth_msg am;
    ack_fields(&am, m);
    auth_sign(a, &am, (uint8_t *)m->mac);
}

bool faultlcm_verify_ack(struct auth *a, const hil_faultack_t *m)
{
    struct auth_msg am;
    ack_fields(&am, m);
    return auth_verify(a, &am, (const uint8_t *)m->mac);
}

int64_t faultlcm_next_seq(int64_t last)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    int64_t now = (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
    return now > last ? now : last + 1;
}

/* Said in faultd's log, at most this often, so a flood of forgeries cannot fill it. */
#define SAY_EVERY 64

static void say(atomic_ullong *count, const char *what, const struct faultlcm *l)
{
    unsigned long long n = atomic_fetch_add(count, 1) + 1;
    if (n == 1 || n % SAY_EVERY == 0)
        fprintf(stderr, "faultd: dropped %s on %s (%llu so far): %s\n",
                count == &l->unsigned_ ? "a fault command not signed with this run's key"
                                       : "a copy of a fault command already taken",
                l->channel, n, what);
}

static void answer(struct faultlcm *l, int64_t seq, int status, double value, const char *text)
{
    hil_faultack_t a = {.seq = seq, .status = (int8_t)status, .value = value, .text = (char *)text};
    faultlcm_sign_ack(&l->auth, &a);
    if (hil_faultack_t_publish(l->lcm, l->ack_channel, &a) < 0)
        fprintf(stderr, "faultd: cannot answer on %s\n", l->ack_channel);
}

static void on_cmd(const lcm_recv_buf_t *rbuf, const char *channel, const hil_faultcmd_t *m,
                   void *user)
{
    (void)rbuf;
    (void)channel;
    struct faultlcm *l = user;
    atomic_fetch_add(&l->received, 1);
    if (!faultlcm_verify_cmd(&l->auth, m)) {
        say(&l->unsigned_, "another user's, another run's, or forged", l);
        return;
    }
    if (m->seq <= l->log->last_seq) {
        char why[96];
        snprintf(why, sizeof why, "seq %lld, not above the last taken %lld", (long long)m->seq,
                 (long long)l->log->last_seq);
        say(&l->replayed, why, l);
        return;
    }
    l->log->last_seq = m->seq;
    struct faultcmd c = {.kind = m->kind, .on = m->on, .channel = m->channel, .value = m->value};
    const char *kind = c.kind >= 0 && c.kind < FAULTCMD_KINDS
                           ? scenario_fault_kind_name((enum scen_fault_kind)c.kind)
                           : "?";
    char text[160];
    if (faultcmd_normalize(&c, l->frame_hz) < 0) {
        atomic_fetch_add(&l->refused, 1);
        snprintf(text, sizeof text, "refused: %s", !isfinite(m->value) ? "the value is not a finite number"
                                                   : c.kind < 0 || c.kind >= FAULTCMD_KINDS
                                                       ? "an unknown fault kind"
                                                       : "an unknown channel");
        answer(l, m->seq, FAULTACK_REFUSED, m->value, text);
        return;
    }
    if (faultcmd_log_push(l->log, &c) < 0) {
        atomic_fetch_add(&l->full, 1);
        answer(l, m->seq, FAULTACK_REFUSED, c.value,
               "refused: faultd's command log is full (its tick loop is behind)");
        return;
    }
    bool same = c.value == m->value && (c.channel == m->channel || m->channel == 0);
    if (!c.on)
        snprintf(text, sizeof text, "manual %s off at the next tick", kind);
    else if (c.kind == SCEN_FAULT_DELAY)
        snprintf(text, sizeof text, "manual %s on %s %.9g ms at the next tick%s", kind,
                 faultcmd_channel_name(c.channel), c.value * 1e3,
                 same ? "" : " (whole frames of the bench's rate, within the delay line)");
    else
        snprintf(text, sizeof text, "manual %s on%s%s at the next tick%s", kind,
                 c.channel ? " " : "", faultcmd_channel_name(c.channel),
                 same ? "" : " (the value clipped to what faultd applies)");
    answer(l, m->seq, same || !c.on ? FAULTACK_TAKEN : FAULTACK_CHANGED, c.value, text);
}

static void *run(void *arg)
{
    struct faultlcm *l = arg;
    /* LCM's socket and our wake-up descriptor: faultlcm_stop ends the wait at once
     * (a timeout would hold every run's end back by up to its length). */
    struct pollfd fds[2] = {{.fd = lcm_get_fileno(l->lcm), .events = POLLIN},
                            {.fd = l->wake_fd, .events = POLLIN}};
    while (!atomic_load(&l->quit)) {
        int n = poll(fds, 2, -1);
        if (n < 0 && errno != EINTR)
            break;
        if (n > 0 && (fds[0].revents & (POLLERR | POLLHUP | POLLNVAL)))
            break; /* no more commands, but no busy loop either */
        if (n > 0 && (fds[0].revents & POLLIN) && lcm_handle(l->lcm) < 0)
            break;
    }
    return NULL;
}

int faultlcm_start(struct faultlcm *l, const char *url, const char *instance,
                   uint32_t frame_hz, const uint8_t key[AUTH_KEY_BYTES],
                   struct faultcmd_log *log, struct hb_err *e)
{
    memset(l, 0, sizeof *l);
    l->log = log;
    l->frame_hz = frame_hz;
    faultlcm_channel(l->channel, sizeof l->channel, instance);
    faultlcm_ack_channel(l->ack_channel, sizeof l->ack_channel, instance);
    if (auth_init(&l->auth, key) < 0)
        return hb_err_set(e, -EIO, "libcrypto has no HMAC-SHA256: no manual fault commands");
    lcm_t *lcm = lcm_create(url);
    if (!lcm) {
        auth_free(&l->auth);
        return hb_err_set(e, -EIO, "LCM URL %s did not open: no manual fault commands",
                           url ? url : "(default)");
    }
    l->lcm = lcm;
    int rc;
    if (!(l->sub = hil_faultcmd_t_subscribe(lcm, l->channel, on_cmd, l))) {
        lcm_destroy(lcm);
        l->lcm = NULL;
        auth_free(&l->auth);
        return hb_err_set(e, -EIO, "cannot subscribe to %s", l->channel);
    }
    if (lcm_get_fileno(lcm) < 0) {
        rc = hb_err_set(e, -EIO, "LCM URL %s has no descriptor to wait on",
                         url ? url : "(default)");
        goto fail;
    }
    if ((l->wake_fd = eventfd(0, EFD_CLOEXEC)) < 0) {
        rc = hb_err_set(e, -errno, "cannot make the LCM thread's eventfd: %s", strerror(errno));
        goto fail;
    }
    if ((rc = pthread_create(&l->thread, NULL, run, l))) {
        close(l->wake_fd);
        rc = hb_err_set(e, -rc, "cannot start the LCM thread: %s", strerror(rc));
        goto fail;
    }
    l->running = true;
    return 0;
fail:
    hil_faultcmd_t_unsubscribe(lcm, l->sub);
    lcm_destroy(lcm);
    l->lcm = NULL;
    auth_free(&l->auth);
    return rc;
}

void faultlcm_stop(struct faultlcm *l)
{
    if (!l->running)
        return;
    atomic_store(&l->quit, 1);
    uint64_t one = 1;
    if (write(l->wake_fd, &one, sizeof one) != sizeof one)
        perror("faultd: waking the LCM thread");
    pthread_join(l->thread, NULL);
    close(l->wake_fd);
    /* lcm_destroy does not free the subscription hil_faultcmd_t_subscribe allocated. */
    hil_faultcmd_t_unsubscribe(l->lcm, l->sub);
    lcm_destroy(l->lcm);
    l->lcm = NULL;
    auth_free(&l->auth);
    l->running = false;
}
