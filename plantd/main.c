/* plantd: the feed-drive model as a bench daemon (the paper's real-time computer).
 *
 * Each frame it reads the drive command of tick k from the `drive` ring, integrates
 * plant_hz/frame_hz substeps of the model (plant/plant.h) and publishes the state
 * with the encoder models' counts on the `state` ring: the plant stage
 * (plantd/stage.h) run by node_run. Its state lives in a checkpoint, so after
 * SIGKILL and a restart it continues from the last completed batch (bit-identically
 * in lockstep mode). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/conf.h"
#include "node/cli.h"
#include "node/stage.h"
#include "node/topo.h"
#include "plantd/stage.h"
#include "scenario/scenario.h"

int main(int argc, char **argv)
{
    const char *params = NULL, *wait = NULL, *axis = NULL;
    const struct cli_opt own[] = {
        {"axis", "  --axis NAME            the scenario's axis it is (default: the first);\n"
                 "                         its rings are NAME.drive and NAME.state",
         &axis},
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
    struct hb_err e = {0};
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
    }
    static struct plant_stage ps;
    char name[TOPO_NAME_MAX] = "plantd";
    if (axis) {
        if (params || (ps.axis = scenario_axis(&s, axis)) < 0) {
            fprintf(stderr, "plantd: --axis %s: %s\n", axis,
                    params ? "an axis is one of a scenario's, not of --params"
                           : "the scenario has no such axis");
            return 1;
        }
        p = s.axes[ps.axis].plant;
        topo_daemon_name(ps.axis, axis, "plantd", name, sizeof name);
    }
    ps.params = &p;
    struct stage st = {&plant_stage_ops, &ps, NULL, 0, name};
    struct node_run_cfg cfg = {.instance = c.instance,
                               .s = params ? NULL : &s,
                               .ticks = c.ticks,
                               .wait_set = params || wait,
                               .wait = wk,
                               .spin_ns = spin_ns};
    return node_run(&st, &cfg);
}
