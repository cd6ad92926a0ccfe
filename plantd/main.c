/* plantd: the feed-drive model as a bench daemon (the paper's real-time computer).
 *
 * Each frame it reads the drive command of tick k from the `drive` ring, integrates
 * plant_hz/frame_hz substeps of the model (plant/plant.h) and publishes the state
 * with the encoder models' counts on the `state` ring. Its state lives in a
 * checkpoint, so after SIGKILL and a restart it continues from the last completed
 * tick (bit-identically in lockstep mode). */
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/conf.h"
#include "node/daemon.h"
#include "node/node.h"
#include "plant/plant.h"
#include "scenario/scenario.h"

struct plantd_state {
    struct plant_state ps;
    int32_t last_flags;
    int32_t pad_;
};

static void usage(FILE *f)
{
    fprintf(f,
            "usage: plantd [options]\n"
            "The feed-drive model of a bench instance: reads `drive`, writes `state`.\n"
            "hil run starts it; run it by hand only against an instance that exists.\n\n"
            "  -i, --instance NAME   bench instance (default: hil)\n"
            "  -p, --params FILE     plant parameters (default: params/paper.ini)\n"
            "  -S, --set KEY=VALUE   override a parameter, e.g. --set mass_kg=80\n"
            "  -s, --scenario FILE   take [plant] params/overrides and [bench] wait from a\n"
            "                        scenario file (what hil run passes)\n"
            "  -w, --wait KIND       spin | spin-futex | futex (default: spin-futex)\n"
            "  -n, --ticks N         exit after N ticks (tests)\n"
            "  -h, --help            this text\n\n"
            "examples:\n"
            "  plantd --instance bench1 --params params/paper.ini\n"
            "  plantd --params my.ini --set stribeck=off\n");
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {
        {"instance", required_argument, 0, 'i'}, {"params", required_argument, 0, 'p'},
        {"set", required_argument, 0, 'S'},      {"scenario", required_argument, 0, 's'},
        {"wait", required_argument, 0, 'w'},     {"ticks", required_argument, 0, 'n'},
        {"help", no_argument, 0, 'h'},           {0, 0, 0, 0}};
    const char *instance = "hil", *params = "params/paper.ini", *scenario = NULL;
    enum shm_wait_kind wk = SHM_WAIT_SPIN_FUTEX;
    long max_ticks = -1;
    struct hil_err e = {0};
    struct conf sets;
    conf_init(&sets);
    int c;
    while ((c = getopt_long(argc, argv, "i:p:S:s:w:n:h", opts, NULL)) != -1) {
        switch (c) {
        case 'i':
            instance = optarg;
            break;
        case 'p':
            params = optarg;
            break;
        case 's':
            scenario = optarg;
            break;
        case 'S': {
            char a[320];
            snprintf(a, sizeof a, "plant.%s", optarg);
            if (conf_set(&sets, a, &e) < 0) {
                fprintf(stderr, "plantd: %s\n", e.msg);
                return 1;
            }
            break;
        }
        case 'w':
            if (shm_wait_parse(optarg, &wk) < 0) {
                fprintf(stderr, "plantd: --wait %s: expected spin, spin-futex or futex\n",
                        optarg);
                return 1;
            }
            break;
        case 'n':
            max_ticks = strtol(optarg, NULL, 10);
            break;
        case 'h':
            usage(stdout);
            return 0;
        default:
            usage(stderr);
            return 1;
        }
    }
    if (optind < argc) {
        fprintf(stderr, "plantd: unexpected argument '%s'\n", argv[optind]);
        return 1;
    }

    struct plant_params p;
    struct conf sc;
    int rc;
    if (scenario) {
        rc = conf_load(&sc, scenario, &e);
        if (rc == 0)
            rc = scenario_plant_params(&sc, &sets, &p, &e);
        conf_free(&sc);
    } else {
        rc = plant_params_load(&p, params, &e);
        if (rc == 0 && sets.n)
            rc = plant_params_apply(&p, &sets, "plant", &e);
    }
    conf_free(&sets);
    if (rc < 0) {
        fprintf(stderr, "plantd: %s\n", e.msg);
        return 1;
    }

    daemon_signals();
    struct node n;
    struct node_in in;
    struct node_out out;
    if (node_open(&n, "plantd", instance, &daemon_stop, &e) < 0 ||
        node_input(&n, &in, "drive", &e) < 0 || node_output(&n, &out, "state", &e) < 0) {
        fprintf(stderr, "plantd: %s\n", e.msg);
        return 1;
    }
    node_set_wait(&n, wk, 5000);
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
    for (; (k = node_next(&n, k)) >= 0; k++) {
        hil_drive_t d = {0};
        if (node_read(&n, &in, k, &d) < 0)
            break;
        struct plant_out o;
        plant_frame(&pl, d.u_v, d.enable, substeps, &o);
        hil_state_t s = {
            .tick = k,
            .x_table_m = o.x_table_m,
            .x_motor_m = o.x_motor_m,
            .v_mps = o.v_mps,
            .a_mps2 = o.a_mps2,
            .f_drive_n = o.f_drive_n,
            .f_friction_n = o.f_friction_n,
            .defl_m = o.defl_m,
            .motor_counts = o.motor_counts,
            .scale_counts = o.scale_counts,
            .flags = o.flags & PLANT_FLAG_STATE_MASK,
        };
        if (node_publish(&n, &out, k, &s) < 0)
            break;
        int ends = (PLANT_FLAG_END_LO | PLANT_FLAG_END_HI);
        if ((o.flags & ends) != (st.last_flags & ends))
            node_event(&n, k, HIL_EV_END_STOP, (o.flags & ends) != 0, o.x_table_m,
                       (o.flags & ends) ? "table at the %s end stop" : "table left the end stop",
                       (o.flags & PLANT_FLAG_END_LO) ? "lower" : "upper");
        st.last_flags = o.flags;
        st.ps = pl.s;
        node_commit(&n, &st, k);
        if (max_ticks > 0 && ++ran >= max_ticks)
            break;
    }
    node_close(&n);
    return 0;
}
