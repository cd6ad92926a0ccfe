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
 */
#ifndef HIL_IOD_LCMIO_H
#define HIL_IOD_LCMIO_H

#include <errno.h>
#include <lcm/lcm.h>
#include <stdio.h>

#include "common/err.h"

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
                                lcm_msg_handler_t h, void *user, struct hil_err *e)
{
    lcm_t *l = lcm_create(url);
    if (!l) {
        hil_err_set(e, -EIO,
                    "lcm: cannot open LCM URL '%s' ([iod] lcm_url; for UDP multicast "
                    "the machine needs a multicast route, e.g. on lo)", url);
        return NULL;
    }
    if (!lcm_subscribe(l, channel, h, user)) {
        hil_err_set(e, -EIO, "lcm: cannot subscribe to %s", channel);
        lcm_destroy(l);
        return NULL;
    }
    return l;
}

#endif
