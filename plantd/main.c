/* plantd: the feed-drive model as a bench daemon (the paper's real-time computer).
 *
 * Each frame it reads the drive command of tick k from the `drive` ring, integrates
 * plant_hz/frame_hz substeps of the model (plant/plant.h) and publishes the state
 * with the encoder models' counts on the `state` ring. Its state lives in a
 * checkpoint, so after SIGKILL and a restart it continues from the last completed
 * tick (bit-identically in lockstep mode). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/conf.h"
#include "node/cli.h"
#include "node/daemon.h"
#include "node/node.h"
#include "plant/plant.h"
#include "plant/state_msg.h"
#include "scenario/scenario.h"

struct plantd_state {
    struct plant_state ps;
    int32_t last_flags;
    int32_t pad_;
};

/* Frames first .. last of a batch (node.h). Returns 0 or negative errno. */
static int run_batch(struct node *n, struct node_in *in, struct node_out *out,
                     struct plant *pl, struct plantd_state *st, int substeps, int64_t first,
                     int64_t last)
{
    for (int64_t k = first; k <= last; k++) {
        hil_drive_t d = {0};
        int rc = node_read(n, in, k, &d);
        if (rc < 0)
            return rc;
        struct plant_out o;
        plant_frame(pl, d.u_v, d.enable, substeps, &o);
        hil_state_t s = plant_state_msg(k, &o);
        if ((rc = node_publish(n, out, k, &s)) < 0)
            return rc;
        char t[64];
        int ev = plant_end_stop_event(st->last_flags, o.flags, t, sizeof t);
        if (ev >= 0)
            node_event(n, k, HIL_EV_END_STOP, ev, o.x_table_m, "%s", t);
        st->last_flags = o.flags;
    }
    st->ps = pl->s;
    return 0;
}

int main(int argc, char **argv)
{
    const char *params = NULL, *wait = NULL;
    const struct cli_opt own[] = {
        {"params", "  -p, --params FILE      plant parameters (instead of the scenario's [plant]);\n"
                   "                         --set plant.KEY=VALUE overrides them",
         &params},
        {"wait", "  --wait KIND            spin | spin-futex | futex (default: the scenario's)", &wait},
        {NULL, NULL, NULL}};
    struct cli c;
    if (cli_parse(&c, argc, argv, "plantd",
                  "The feed-drive model (paper section 2.2) of a bench instance: reads `drive`,\n"
                  "integrates plant_hz/frame_hz substeps a frame, writes `state` with the\n"
                  "encoder models' counts. After SIGKILL and a restart it continues from its\n"
                  "checkpoint.\n"
                  "example: plantd --instance bench1 --params params/paper.ini --set plant.stribeck=off",
                  own))
        return 1;
    struct hil_err e = {0};
    static struct scenario s;
    enum shm_wait_kind wk = SHM_WAIT_SPIN_FUTEX;
    int64_t spin_ns = 5000;
    if (wait && shm_wait_parse(wait, &wk) < 0) {
        fprintf(stderr, "plantd: --wait %s: expected spin, spin-futex or futex\n", wait);
        return 1;
    }
    struct plant_params p;
    if (params) {
        /* A params file and --set plant.KEY=VALUE overrides, no scenario. */
        struct conf sets;
        conf_init(&sets);
        int rc = plant_params_load(&p, params, &e);
        for (int i = 0; rc == 0 && i < c.nsets; i++)
            rc = conf_set(&sets, c.sets[i], &e);
        if (rc == 0 && sets.n)
            rc = plant_params_apply(&p, &sets, "plant", &e);
        if (rc == 0)
            rc = conf_unused(&sets, &e);
        conf_free(&sets);
        if (rc < 0) {
            fprintf(stderr, "plantd: %s\n", e.msg);
            return 1;
        }
    } else {
        if (cli_scenario(&c, "plantd", &s))
            return 1;
        p = s.plant;
        if (!wait) {
            wk = s.bench.wait;
            spin_ns = s.bench.spin_ns;
        }
    }
    daemon_signals();
    struct node n;
    struct node_in in;
    struct node_out out;
    if (node_open(&n, "plantd", c.instance, &daemon_stop, &e) < 0 ||
        node_input(&n, &in, "drive", &e) < 0 || node_output(&n, &out, "state", &e) < 0) {
        fprintf(stderr, "plantd: %s\n", e.msg);
        return 1;
    }
    node_set_wait(&n, wk, spin_ns);
    if (!params)
        cli_setup_node(&s, &n, "plantd", 0);
    static struct plant pl;
    if (plant_init(&pl, &p, 1.0 / n.plant_hz, &e) < 0) {
        fprintf(stderr, "plantd: %s\n", e.msg);
        return 1;
    }
    int substeps = (int)(n.plant_hz / n.frame_hz);
    struct plantd_state st = {.ps = pl.s, .last_flags = PLANT_FLAG_STUCK};
    int64_t k = node_restore(&n, &st, sizeof st, &e);
    if (k < 0) {
        fprintf(stderr, "plantd: %s\n", e.msg);
        return 1;
    }
    pl.s = st.ps;
    double frame_s = 1.0 / n.frame_hz;
    if (!n.restarted && p.feedback_delay && p.scale_delay_s > plant_delay_max_s(frame_s))
        node_event(&n, 0, HIL_EV_INFO, true, p.scale_delay_s,
                   "scale delay %.3g s beyond the delay line (%.3g s), clamped",
                   p.scale_delay_s, plant_delay_max_s(frame_s));

    long ran = 0;
    for (; (k = node_next(&n, k)) >= 0; k = n.batch_last + 1) {
        if (run_batch(&n, &in, &out, &pl, &st, substeps, k, n.batch_last) < 0)
            break;
        node_commit(&n, &st, n.batch_last);
        ran += n.batch_last - k + 1;
        if (c.ticks > 0 && ran >= c.ticks)
            break;
    }
    node_close(&n);
    return 0;
}
