/* faultd: fault and delay injection on both paths of the loop (faultd/faults.h).
 * cmd -> faults -> drive, state -> faults -> fb; every fault switching on or off is
 * an event. Manual faults (faultd/faultcmd.h) come from LCM (msg/faultlcm.h) and
 * from a replay script: the fault stage (faultd/stage.h) run by node_run. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "msg/faultlcm.h"
#include "faultd/stage.h"
#include "node/cli.h"

struct faultd {
    struct fault_stage t;
    struct faultlcm lcm;
    const char *url, *instance;
    uint32_t frame_hz;
};

/* After the restore: the manual commands of hil scope come in from here on. */
static void start_lcm(void *arg)
{
    struct faultd *d = arg;
    struct hb_err e = {0};
    if ((!d->url || strcmp(d->url, "none")) && d->t.have_key &&
        faultlcm_start(&d->lcm, d->url, d->instance, d->frame_hz, d->t.key, d->t.cmds, &e) < 0)
        fprintf(stderr, "faultd: warning: %s\n", e.msg);
}

/* Before the command log (scratch memory) goes. */
static void stop_lcm(void *arg)
{
    struct faultd *d = arg;
    faultlcm_stop(&d->lcm);
}

int main(int argc, char **argv)
{
    const char *manual = NULL, *url = NULL;
    const struct cli_opt own[] = {
        {"manual", "  --manual FILE          also apply this script's manual fault commands at\n"
                   "                         their ticks (hil run --replay-faults writes it)",
         &manual},
        {"lcm-url", "  --lcm-url URL          where manual fault commands come from, channel\n"
                    "                         hil.<instance>.fault (default $LCM_DEFAULT_URL or\n"
                    "                         LCM's default; \"none\": off)",
         &url},
        {NULL, NULL, NULL}};
    struct cli c;
    static struct scenario s;
    if (cli_load(&c, argc, argv, "faultd",
                 "Fault injection: collision and saturation on the command path (cmd ->\n"
                 "drive), encoder loss, delay, noise, dropouts and stuck values on the\n"
                 "feedback path (state -> fb), as the scenario's [fault.NAME] sections say,\n"
                 "and by hand (hil scope) on LCM.",
                 own, &s))
        return 1;
    static struct faultd d;
    d.t.manual = manual;
    d.url = url;
    d.instance = c.instance;
    d.frame_hz = s.bench.frame_hz;
    struct stage st = {&fault_stage_ops, &d.t, NULL, 0, NULL};
    int rc = node_run(&st, &(struct node_run_cfg){.instance = c.instance,
                                                   .s = &s,
                                                   .ticks = c.ticks,
                                                   .started = start_lcm,
                                                   .stopping = stop_lcm,
                                                   .arg = &d});
    if (d.lcm.received)
        fprintf(stderr, "faultd: %llu manual fault commands received: %llu not signed with "
                        "the run's key, %llu copies, %llu refused, %llu dropped for a full log\n",
                (unsigned long long)d.lcm.received, (unsigned long long)d.lcm.unsigned_,
                (unsigned long long)d.lcm.replayed, (unsigned long long)d.lcm.refused,
                (unsigned long long)d.lcm.full);
    return rc;
}
