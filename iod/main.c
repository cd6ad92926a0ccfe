/* iod: the bench's I/O between the controller and the simulated axis.
 *
 * Each frame: the driver reads the controller's command (the paper's ADC), iod
 * publishes it on `cmd`; then it reads the feedback of the frame from `fb` (after
 * faultd) and the driver outputs it to the controller (the paper's encoder
 * interface). The hardware is behind the driver table of iod/driver.h. */
#include <errno.h>
#include <stdio.h>
#include <string.h>

#include "iod/driver.h"
#include "node/cli.h"
#include "node/daemon.h"
#include "node/node.h"

struct iod_state {
    uint8_t drv[IOD_DRIVER_STATE_MAX];
    uint64_t held;
    int32_t enabled;
    int32_t pad_;
};

/* Frames first .. last of a batch (node.h): the command path of every frame, then
 * the feedback path of every frame (the ADC sample of frame k never depends on the
 * encoder output of frame k-1). Returns 0 or negative errno. */
static int run_batch(struct node *n, struct iod_driver *d, struct node_out *out_cmd,
                     struct node_in *in_fb, struct iod_state *st, int64_t first, int64_t last)
{
    for (int64_t k = first; k <= last; k++) {
        hil_cmd_t cmd = {0};
        int rc = d->ops->read_command(d, k, &cmd);
        if (rc < 0)
            return rc;
        st->held += rc != NODE_FRESH;
        if (cmd.enable != st->enabled) {
            node_event(n, k, HIL_EV_DRIVE, cmd.enable, 0, "drive %s by the controller",
                       cmd.enable ? "enabled" : "disabled");
            st->enabled = cmd.enable;
        }
        if ((rc = node_publish(n, out_cmd, k, &cmd)) < 0)
            return rc;
    }
    for (int64_t k = first; k <= last; k++) {
        hil_fb_t fb = {0};
        int rc = node_read(n, in_fb, k, &fb);
        if (rc < 0)
            return rc;
        /* Realtime, nothing measured yet: the encoder lines stay as they are. */
        if (rc != NODE_NONE && (rc = d->ops->write_feedback(d, k, &fb)) < 0) {
            if (rc != -ECANCELED)
                fprintf(stderr, "iod: %s driver: %s\n", d->ops->name, strerror(-rc));
            return rc;
        }
    }
    memcpy(st->drv, d->state, sizeof st->drv);
    return 0;
}

int main(int argc, char **argv)
{
    struct cli c;
    if (cli_parse(&c, argc, argv, "iod",
                  "The bench's I/O: the controller's command in (cmd ring), the encoder\n"
                  "counts out (fb ring), through the driver of [iod] driver (shmwire,\n"
                  "socketcan, lcm).", NULL))
        return 1;
    static struct scenario s;
    if (cli_scenario(&c, "iod", &s))
        return 1;
    struct hil_err e = {0};
    daemon_signals();
    struct node n;
    struct node_out out_cmd;
    struct node_in in_fb;
    struct iod_driver d = {.ops = iod_driver_for(s.iod.driver), .s = &s, .n = &n};
    if (node_open(&n, "iod", c.instance, &daemon_stop, &e) < 0 ||
        node_output(&n, &out_cmd, "cmd", &e) < 0 || node_input(&n, &in_fb, "fb", &e) < 0 ||
        d.ops->open(&d, &e) < 0) {
        fprintf(stderr, "iod: %s\n", e.msg);
        return 1;
    }
    cli_setup_node(&s, &n, "iod", 1);
    struct iod_state st = {0};
    int64_t k = node_restore(&n, &st, sizeof st, &e);
    if (k < 0) {
        fprintf(stderr, "iod: %s\n", e.msg);
        return 1;
    }
    memcpy(d.state, st.drv, sizeof d.state);
    long ran = 0;
    int rc = 0;
    for (; (k = node_next(&n, k)) >= 0; k = n.batch_last + 1) {
        if ((rc = run_batch(&n, &d, &out_cmd, &in_fb, &st, k, n.batch_last)) < 0)
            break;
        node_commit(&n, &st, n.batch_last);
        ran += n.batch_last - k + 1;
        if (c.ticks > 0 && ran >= c.ticks)
            break;
    }
    /* The node first: it still holds the driver's rings, which close frees. */
    node_close(&n);
    if (d.ops->close)
        d.ops->close(&d);
    return rc < 0 && rc != -ECANCELED && !daemon_stop ? 1 : 0;
}
