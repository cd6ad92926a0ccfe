#include "faultd/faultlcm.h"

#include <errno.h>
#include <lcm/lcm.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include "hil_faultcmd_t.h"

void faultlcm_channel(char *buf, size_t len, const char *instance)
{
    snprintf(buf, len, "hil.%s.fault", instance);
}

static void on_cmd(const lcm_recv_buf_t *rbuf, const char *channel, const hil_faultcmd_t *m,
                   void *user)
{
    (void)rbuf;
    (void)channel;
    struct faultlcm *l = user;
    atomic_fetch_add(&l->received, 1);
    struct faultcmd c = {.kind = m->kind, .on = m->on, .channel = m->channel, .value = m->value};
    if (faultcmd_normalize(&c, l->frame_hz) < 0) {
        atomic_fetch_add(&l->refused, 1);
        return;
    }
    if (faultcmd_log_push(l->log, &c) < 0)
        atomic_fetch_add(&l->full, 1);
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
                   uint32_t frame_hz, struct faultcmd_log *log, struct hil_err *e)
{
    memset(l, 0, sizeof *l);
    l->log = log;
    l->frame_hz = frame_hz;
    faultlcm_channel(l->channel, sizeof l->channel, instance);
    lcm_t *lcm = lcm_create(url);
    if (!lcm)
        return hil_err_set(e, -EIO, "LCM URL %s did not open: no manual fault commands",
                           url ? url : "(default)");
    l->lcm = lcm;
    int rc;
    if (!(l->sub = hil_faultcmd_t_subscribe(lcm, l->channel, on_cmd, l))) {
        lcm_destroy(lcm);
        l->lcm = NULL;
        return hil_err_set(e, -EIO, "cannot subscribe to %s", l->channel);
    }
    if (lcm_get_fileno(lcm) < 0) {
        rc = hil_err_set(e, -EIO, "LCM URL %s has no descriptor to wait on",
                         url ? url : "(default)");
        goto fail;
    }
    if ((l->wake_fd = eventfd(0, EFD_CLOEXEC)) < 0) {
        rc = hil_err_set(e, -errno, "cannot make the LCM thread's eventfd: %s", strerror(errno));
        goto fail;
    }
    if ((rc = pthread_create(&l->thread, NULL, run, l))) {
        close(l->wake_fd);
        rc = hil_err_set(e, -rc, "cannot start the LCM thread: %s", strerror(rc));
        goto fail;
    }
    l->running = true;
    return 0;
fail:
    hil_faultcmd_t_unsubscribe(lcm, l->sub);
    lcm_destroy(lcm);
    l->lcm = NULL;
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
    l->running = false;
}
