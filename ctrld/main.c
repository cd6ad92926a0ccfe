/* ctrld: the reference motion controller as a daemon (ctrld/ctrl.h), standing in for
 * the paper's commercial controller. It is the head of the loop: each frame it waits
 * for the clock, reads its encoder interface, runs the servo loops and writes its DAC,
 * through the driver of [controller] driver. What it saw and did goes on `ctrl`. */
#include <errno.h>
#include <stdio.h>
#include <string.h>

#include "ctrld/ctrl.h"
#include "ctrld/driver.h"
#include "node/cli.h"
#include "node/daemon.h"
#include "node/node.h"

/* Frames first .. last of a batch (node.h). The feedback is read only where the
 * controller uses it (ctrl_needs_feedback); with batches that is their first frame,
 * since the rest of the batch is granted before its feedback exists. Returns 0 or
 * negative errno. */
static int run_batch(struct node *n, struct ctrl_driver *d, struct node_out *out_ctrl,
                     struct ctrl *ctl, int64_t first, int64_t last)
{
    for (int64_t k = first; k <= last; k++) {
        struct ctrl_fb fb;
        int rc = -EAGAIN;
        if (n->horizon == 1 || ctrl_needs_feedback(ctl, k)) {
            if (k != first) {
                fprintf(stderr, "ctrld: frame %lld needs feedback inside a batch of %lld .. "
                                "%lld: the clock's horizon (%u) is not the servo cycle\n",
                        (long long)k, (long long)first, (long long)last, n->horizon);
                return -EPROTO;
            }
            rc = d->ops->read_feedback(d, k, &fb);
            if (rc < 0 && rc != -EAGAIN)
                return rc;
        }
        struct ctrl_out out;
        ctrl_step(ctl, k, rc >= 0 ? &fb : NULL, &out);
        if ((rc = d->ops->write_command(d, k, out.u_v, out.enable)) < 0)
            return rc;
        if (out.killed_now) {
            char t[128];
            ctrl_kill_text(ctl, &out, t, sizeof t);
            node_event(n, k, HIL_EV_KILL, true, out.msg.fe_m, "%s", t);
        }
        if ((rc = node_publish(n, out_ctrl, k, &out.msg)) < 0)
            return rc;
    }
    return 0;
}

int main(int argc, char **argv)
{
    struct cli c;
    if (cli_parse(&c, argc, argv, "ctrld",
                  "The reference controller: trajectory, position loop P, velocity loop PI,\n"
                  "feedforward, following-error limit; semi- or full-closed loop ([controller]\n"
                  "loop). It talks to the bench through its driver ([controller] driver).", NULL))
        return 1;
    static struct scenario s;
    if (cli_scenario(&c, "ctrld", &s))
        return 1;
    struct hil_err e = {0};
    daemon_signals();
    struct node n;
    struct node_out out_ctrl;
    struct ctrl_driver d = {.ops = ctrl_driver_for(s.ctrl.driver), .s = &s, .n = &n};
    static struct ctrl ctl;
    if (node_open(&n, "ctrld", c.instance, &daemon_stop, &e) < 0 ||
        node_output(&n, &out_ctrl, "ctrl", &e) < 0 || d.ops->open(&d, &e) < 0 ||
        ctrl_init(&ctl, &s, &e) < 0) {
        fprintf(stderr, "ctrld: %s\n", e.msg);
        return 1;
    }
    node_set_head(&n, true);
    cli_setup_node(&s, &n, "ctrld", 1);
    int64_t k = node_restore(&n, &ctl.s, sizeof ctl.s, &e);
    if (k < 0) {
        fprintf(stderr, "ctrld: %s\n", e.msg);
        return 1;
    }
    long ran = 0;
    int rc = 0;
    for (; (k = node_next(&n, k)) >= 0; k = n.batch_last + 1) {
        if ((rc = run_batch(&n, &d, &out_ctrl, &ctl, k, n.batch_last)) < 0)
            break;
        node_commit(&n, &ctl.s, n.batch_last);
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
