/* lcmio: what the bench's and the controller's LCM drivers (iod/driver_lcm.c,
 * ctrld/driver_lcm.c) agree on.
 *
 * Two channels per bench instance, one per direction, on the LCM URL of [iod] lcm_url
 * (default udpm://239.255.76.67:7667?ttl=0, UDP multicast on this machine):
 *   hil.<instance>.io.cmd   controller -> bench   hil_cmd_t (msg/cmd.lcm): tick, the
 *                                                 DAC voltage u_v, enable, flags
 *   hil.<instance>.io.fb    bench -> controller   hil_fb_t (msg/fb.lcm): tick, motor
 *                                                 encoder counts, linear-scale counts at
 *                                                 [iod] enc_res_m, flags
 * (logd's telemetry is hil.<instance>.state etc.: no clash.) Every message carries the
 * frame it belongs to, so duplicates, losses and lateness are told by the tick.
 *
 * A hil_cmd_t with LCMIO_REQUEST in flags is not a command: in lockstep mode it asks the
 * bench to send the feedback of frame `tick` again (the controller lost it, or was
 * restarted); the bench answers from the last two frames it keeps.
 *
 * On the wire each travels with its MAC under the run's key (msg/auth.h): hil_io_cmd_t
 * and hil_io_fb_t (msg/io_cmd.lcm, io_fb.lcm), the message and 16 bytes of
 * HMAC-SHA256 over the domain "hil.io.cmd.1" / "hil.io.fb.1" and the fields in order
 * (i64 each; u_v as its IEEE-754 bits). Either end drops a message whose MAC is not
 * right (counted; iod says so in an event), so that another local user cannot drive the
 * axis or feed the controller positions. A copy of a genuine message is one of a frame
 * that came already: a duplicate, dropped as such. The key is in the bench's clock: a
 * controller that is not ours reads it there (it must be the bench's user), or runs
 * with [iod] lcm_auth = off, which lets anyone who can send to the LCM URL drive the
 * axis.
 */
#ifndef HIL_DRV_LCMIO_H
#define HIL_DRV_LCMIO_H

#include <errno.h>
#include <lcm/lcm.h>
#include <stdbool.h>
#include <stdio.h>

#include "common/err.h"
#include "hil_io_cmd_t.h"
#include "hil_io_fb_t.h"
#include "msg/auth.h"

#define LCMIO_REQUEST 0x40000000

/* Channel names of instance (dir: "cmd" or "fb"). */
static inline void lcmio_channel(char *buf, size_t len, const char *instance, const char *dir)
{
    snprintf(buf, len, "hil.%s.io.%s", instance, dir);
}

/* An LCM instance on url, subscribed to channel with h(user): NULL with e set when the
 * URL cannot be opened (for UDP multicast: no multicast route) or the subscription
 * fails. Both drivers open their end this way. */
static inline lcm_t *lcmio_open(const char *url, const char *channel,
                                lcm_msg_handler_t h, void *user, struct hb_err *e)
{
    lcm_t *l = lcm_create(url);
    if (!l) {
        hb_err_set(e, -EIO,
                    "lcm: cannot open LCM URL '%s' ([iod] lcm_url; for UDP multicast "
                    "the machine needs a multicast route, e.g. on lo)", url);
        return NULL;
    }
    if (!lcm_subscribe(l, channel, h, user)) {
        hb_err_set(e, -EIO, "lcm: cannot subscribe to %s", channel);
        lcm_destroy(l);
        return NULL;
    }
    return l;
}

/* One end of the wire, the bench's or the controller's: its LCM instance, both
 * channels' names, and the run's key when messages are signed. */
struct lcmio_end {
    lcm_t *lcm;
    int fd;                   /* the instance's socket, to poll */
    char ch_cmd[96], ch_fb[96];
    struct auth auth;         /* the run's key ([iod] lcm_auth) */
    bool authed;
};

/* Opens x on url for instance, receiving direction rx ("cmd": the bench; "fb": the
 * controller) with h(user); key: the run's key, or NULL to neither sign nor check
 * ([iod] lcm_auth = off). Returns 0, or -EIO with e set, x closed. */
static inline int lcmio_end_open(struct lcmio_end *x, const char *url, const char *instance,
                                 const char *rx, const uint8_t key[AUTH_KEY_BYTES],
                                 lcm_msg_handler_t h, void *user, struct hb_err *e)
{
    lcmio_channel(x->ch_cmd, sizeof x->ch_cmd, instance, "cmd");
    lcmio_channel(x->ch_fb, sizeof x->ch_fb, instance, "fb");
    if (key) {
        if (auth_init(&x->auth, key) < 0)
            return hb_err_set(e, -EIO, "lcm: libcrypto has no HMAC-SHA256 ([iod] lcm_auth)");
        x->authed = true;
    }
    x->lcm = lcmio_open(url, rx[0] == 'c' ? x->ch_cmd : x->ch_fb, h, user, e);
    if (!x->lcm) {
        if (x->authed)
            auth_free(&x->auth);
        x->authed = false;
        return -EIO;
    }
    x->fd = lcm_get_fileno(x->lcm);
    return 0;
}

static inline void lcmio_end_close(struct lcmio_end *x)
{
    if (x->lcm)
        lcm_destroy(x->lcm);
    if (x->authed)
        auth_free(&x->auth);
    x->lcm = NULL;
    x->authed = false;
}

/* The key to sign with, or NULL. */
static inline struct auth *lcmio_end_auth(struct lcmio_end *x)
{
    return x->authed ? &x->auth : NULL;
}

static inline void lcmio_cmd_fields(struct auth_msg *am, const hil_cmd_t *c)
{
    auth_begin(am, "hil.io.cmd.1");
    auth_put_i64(am, c->tick);
    auth_put_f64(am, c->u_v);
    auth_put_i64(am, c->enable);
    auth_put_i64(am, c->flags);
}

static inline void lcmio_fb_fields(struct auth_msg *am, const hil_fb_t *f)
{
    auth_begin(am, "hil.io.fb.1");
    auth_put_i64(am, f->tick);
    auth_put_i64(am, f->motor_counts);
    auth_put_i64(am, f->scale_counts);
    auth_put_i64(am, f->flags);
}

/* The encoded hil_io_cmd_t / hil_io_fb_t of m, signed with a (NULL: a zero MAC, for
 * [iod] lcm_auth = off), into buf. Returns its length, or -1 when it does not fit. */
static inline int lcmio_encode_cmd(struct auth *a, const hil_cmd_t *m, void *buf, int len)
{
    hil_io_cmd_t w = {.cmd = *m};
    if (a) {
        struct auth_msg am;
        lcmio_cmd_fields(&am, m);
        auth_sign(a, &am, w.mac);
    }
    return hil_io_cmd_t_encode(buf, 0, len, &w);
}

static inline int lcmio_encode_fb(struct auth *a, const hil_fb_t *m, void *buf, int len)
{
    hil_io_fb_t w = {.fb = *m};
    if (a) {
        struct auth_msg am;
        lcmio_fb_fields(&am, m);
        auth_sign(a, &am, w.mac);
    }
    return hil_io_fb_t_encode(buf, 0, len, &w);
}

/* Decodes a received message into m. Returns 0, -1 (not the type), or -2 (a is not
 * NULL and the MAC is not right). */
static inline int lcmio_decode_cmd(struct auth *a, const void *buf, int len, hil_cmd_t *m)
{
    hil_io_cmd_t w;
    if (hil_io_cmd_t_decode(buf, 0, len, &w) < 0)
        return -1;
    if (a) {
        struct auth_msg am;
        lcmio_cmd_fields(&am, &w.cmd);
        if (!auth_verify(a, &am, w.mac))
            return -2;
    }
    *m = w.cmd;
    return 0;
}

static inline int lcmio_decode_fb(struct auth *a, const void *buf, int len, hil_fb_t *m)
{
    hil_io_fb_t w;
    if (hil_io_fb_t_decode(buf, 0, len, &w) < 0)
        return -1;
    if (a) {
        struct auth_msg am;
        lcmio_fb_fields(&am, &w.fb);
        if (!auth_verify(a, &am, w.mac))
            return -2;
    }
    *m = w.fb;
    return 0;
}

#endif
