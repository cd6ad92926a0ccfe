#include "can/canif.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

/* Receive buffer: a frame costs about 1 KiB of skb truesize, so this holds a few
 * hundred frames of backlog (a malformed-frame flood on our ids) before the kernel
 * drops (and SO_RXQ_OVFL counts). */
#define CANIF_RCVBUF (1 << 20)

static int open_fd(struct canif *c, struct hb_err *e)
{
    int fd = socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
    if (fd < 0) {
        int err = errno;
        if (err == EAFNOSUPPORT)
            return hb_err_set(e, -EAFNOSUPPORT,
                               "socket(PF_CAN): this kernel has no SocketCAN (CONFIG_CAN); run "
                               "the CAN bench where it has, e.g. under scripts/canvm.sh");
        return hb_err_set(e, -err, "socket(PF_CAN, SOCK_RAW, CAN_RAW): %s", strerror(err));
    }
    int rc = 0;
    unsigned idx = if_nametoindex(c->name);
    if (!idx) {
        rc = hb_err_set(e, -ENODEV,
                         "CAN interface '%s' not found ([iod] can_if; `ip link` lists the "
                         "interfaces, `ip link add dev vcan0 type vcan` makes a virtual one)",
                         c->name);
        goto fail;
    }
    struct can_filter kf[CANIF_MAX_FILTERS];
    for (int i = 0; i < c->nfilt; i++) {
        kf[i].can_id = c->filt[i].id;
        kf[i].can_mask = c->filt[i].mask; /* no CAN_EFF_FLAG in the mask: extended frames
                                             with matching low bits pass too, to be counted */
    }
    int one = 1, own = c->recv_own, buf = CANIF_RCVBUF;
    if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, kf, (socklen_t)(c->nfilt * sizeof kf[0])) <
            0 ||
        setsockopt(fd, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &own, sizeof own) < 0 ||
        setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one) < 0 ||
        setsockopt(fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one) < 0) {
        rc = hb_err_set(e, -errno, "CAN socket options on %s: %s", c->name, strerror(errno));
        goto fail;
    }
    /* A larger queue where permitted (root), else the default. */
    if (setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &buf, sizeof buf) < 0)
        setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &buf, sizeof buf);
    struct sockaddr_can addr = {.can_family = AF_CAN, .can_ifindex = (int)idx};
    if (bind(fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
        rc = hb_err_set(e, -errno, "bind to CAN interface %s: %s", c->name, strerror(errno));
        goto fail;
    }
    c->fd = fd;
    c->ifindex = (int)idx;
    return 0;
fail:
    close(fd);
    return rc;
}

int canif_open(struct canif *c, const char *name, const struct canif_filter *f, int n,
               bool recv_own, struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    c->fd = -1;
    if (n > CANIF_MAX_FILTERS)
        return hb_err_set(e, -EINVAL, "canif: too many filters");
    if (strlen(name) >= sizeof c->name || !name[0])
        return hb_err_set(e, -EINVAL, "CAN interface name '%s': 1 to %zu characters", name,
                           sizeof c->name - 1);
    snprintf(c->name, sizeof c->name, "%s", name);
    memcpy(c->filt, f, (size_t)n * sizeof *f);
    c->nfilt = n;
    c->recv_own = recv_own;
    return open_fd(c, e);
}

int canif_reopen(struct canif *c, struct hb_err *e)
{
    if (c->fd >= 0)
        close(c->fd);
    c->fd = -1;
    c->ovfl_seen = 0;
    return open_fd(c, e);
}

int canif_recv(struct canif *c, struct canif_rx *rx)
{
    struct can_frame cf;
    struct iovec iov = {&cf, sizeof cf};
    union {
        char buf[CMSG_SPACE(sizeof(struct timespec)) + CMSG_SPACE(sizeof(uint32_t))];
        struct cmsghdr align;
    } ctl;
    struct msghdr mh = {.msg_iov = &iov,
                        .msg_iovlen = 1,
                        .msg_control = ctl.buf,
                        .msg_controllen = sizeof ctl.buf};
    ssize_t r;
    do
        r = recvmsg(c->fd, &mh, MSG_DONTWAIT);
    while (r < 0 && errno == EINTR);
    if (r < 0)
        return errno == EAGAIN || errno == EWOULDBLOCK ? 0 : -errno;
    memset(rx, 0, sizeof *rx);
    if ((size_t)r < sizeof cf) {
        /* Not a classic frame (CAN FD is off, so this does not happen): a bad one. */
        rx->f.id = 0xFFFFFFFF;
        return 1;
    }
    for (struct cmsghdr *cm = CMSG_FIRSTHDR(&mh); cm; cm = CMSG_NXTHDR(&mh, cm)) {
        if (cm->cmsg_level != SOL_SOCKET)
            continue;
        if (cm->cmsg_type == SCM_TIMESTAMPNS) {
            struct timespec ts;
            memcpy(&ts, CMSG_DATA(cm), sizeof ts);
            rx->ts_ns = (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
        } else if (cm->cmsg_type == SO_RXQ_OVFL) {
            uint32_t ov;
            memcpy(&ov, CMSG_DATA(cm), sizeof ov);
            /* The kernel's counter of the socket: what grew since the last frame. */
            c->dropped += (uint32_t)(ov - c->ovfl_seen);
            c->ovfl_seen = ov;
        }
    }
    rx->own = (mh.msg_flags & MSG_CONFIRM) != 0;
    rx->error = (cf.can_id & CAN_ERR_FLAG) != 0;
    rx->f.eff = (cf.can_id & CAN_EFF_FLAG) != 0;
    rx->f.rtr = (cf.can_id & CAN_RTR_FLAG) != 0;
    rx->f.id = cf.can_id & (rx->f.eff ? CAN_EFF_MASK : CAN_SFF_MASK);
    rx->f.len = cf.len > 8 ? 8 : cf.len;
    memcpy(rx->f.data, cf.data, 8);
    return 1;
}

int canif_send(struct canif *c, const struct canopen_frame *f)
{
    struct can_frame cf;
    memset(&cf, 0, sizeof cf);
    cf.can_id = f->id | (f->eff ? CAN_EFF_FLAG : 0) | (f->rtr ? CAN_RTR_FLAG : 0);
    cf.len = f->len;
    memcpy(cf.data, f->data, f->len);
    /* A full transmit queue (a real controller's, not vcan's) drains within a few
     * frame times: retry briefly, then report. */
    for (int tries = 0;; tries++) {
        ssize_t r = write(c->fd, &cf, sizeof cf);
        if (r == (ssize_t)sizeof cf)
            return 0;
        if (r >= 0)
            return -EIO;
        if (errno == EINTR)
            continue;
        if ((errno == ENOBUFS || errno == EAGAIN) && tries < 20) {
            struct pollfd p = {c->fd, POLLOUT, 0};
            poll(&p, 1, 1);
            continue;
        }
        return errno == EAGAIN ? -ENOBUFS : -errno;
    }
}

int canif_wait(struct canif *c, int64_t timeout_ns)
{
    if (timeout_ns < 0)
        timeout_ns = 0;
    struct pollfd p = {c->fd, POLLIN, 0};
    struct timespec ts = {timeout_ns / 1000000000, timeout_ns % 1000000000};
    int r = ppoll(&p, 1, &ts, NULL);
    if (r < 0)
        return -errno;
    return r > 0;
}

int canif_link(struct canif *c)
{
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", c->name);
    if (ioctl(c->fd, SIOCGIFFLAGS, &ifr) < 0)
        return errno == ENODEV || errno == ENXIO ? -ENODEV : -errno;
    /* A vcan comes back the moment it is up; a real controller also needs the carrier. */
    return (ifr.ifr_flags & IFF_UP) && (ifr.ifr_flags & IFF_RUNNING) ? 1 : 0;
}

void canif_close(struct canif *c)
{
    if (c->fd >= 0)
        close(c->fd);
    c->fd = -1;
}
