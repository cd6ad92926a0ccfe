/* faultd: fault and delay injection on both paths of the loop (faultd/faults.h).
 * cmd -> faults -> drive, state -> faults -> fb; every fault switching on or off is
 * an event. Manual faults (faultd/faultcmd.h) come from LCM (faultd/faultlcm.h) and
 * from a replay script. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "faultd/faultcmd.h"
#include "faultd/faultlcm.h"
#include "faultd/faults.h"
#include "node/cli.h"
#include "node/daemon.h"
#include "node/node.h"

struct faultd {
    struct node n;
    struct node_in in_cmd, in_state;
    struct node_out out_drive, out_fb;
    struct faults f;
    struct faultcmd_script script;
    struct faultcmd_log *cmds;
    struct faults_switches *sw; /* per frame of a batch */
    int64_t first;              /* the first tick this process ran */
};

/* Frames first .. last of a batch (node.h): the switches and the command path of
 * every frame, then the feedback path of every frame with that frame's switches.
 * Returns 0 or negative errno. */
static int run_batch(struct faultd *d, int64_t first, int64_t last)
{
    struct node *n = &d->n;
    for (int64_t k = first; k <= last; k++) {
        enum { MAXEV = SCEN_MAX_FAULTS + 4 * FAULTS_KINDS };
        struct faults_event ev[MAXEV];
        int nev = faults_update(&d->f, k, ev, MAXEV);
        nev += faultcmd_script_take(&d->script, &d->f, k, ev + nev, MAXEV - nev);
        nev += faultcmd_log_take(d->cmds, &d->f, k, n->restarted && k == d->first, ev + nev,
                                 MAXEV - nev);
        for (int i = 0; i < nev; i++)
            node_event(n, k, HIL_EV_FAULT, ev[i].on, ev[i].value, "%s", ev[i].text);
        faults_switches_get(&d->f, &d->sw[k - first]);
        hil_cmd_t cmd = {.tick = k}; /* nothing ever came: drive off */
        int rc = node_read(n, &d->in_cmd, k, &cmd);
        if (rc < 0)
            return rc;
        hil_drive_t drive;
        faults_cmd(&d->f, k, &cmd, &drive);
        if ((rc = node_publish(n, &d->out_drive, k, &drive)) < 0)
            return rc;
    }
    for (int64_t k = first; k <= last; k++) {
        hil_state_t st;
        int rs = node_read(n, &d->in_state, k, &st);
        if (rs < 0)
            return rs;
        faults_switches_set(&d->f, &d->sw[k - first]);
        hil_fb_t fb;
        if (rs != NODE_NONE) {
            faults_fb(&d->f, k, &st, &fb);
            int rc = node_publish(n, &d->out_fb, k, &fb);
            if (rc < 0)
                return rc;
        }
    }
    return 0;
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
    if (cli_parse(&c, argc, argv, "faultd",
                  "Fault injection: collision and saturation on the command path (cmd ->\n"
                  "drive), encoder loss, delay, noise, dropouts and stuck values on the\n"
                  "feedback path (state -> fb), as the scenario's [fault.NAME] sections say,\n"
                  "and by hand (hil scope) on LCM.", own))
        return 1;
    static struct scenario s;
    if (cli_scenario(&c, "faultd", &s))
        return 1;
    struct hil_err e = {0};
    daemon_signals();
    static struct faultd d;
    struct node *n = &d.n;
    if (node_open(n, "faultd", c.instance, &daemon_stop, &e) < 0 ||
        node_input(n, &d.in_cmd, "cmd", &e) < 0 || node_input(n, &d.in_state, "state", &e) < 0 ||
        node_output(n, &d.out_drive, "drive", &e) < 0 || node_output(n, &d.out_fb, "fb", &e) < 0) {
        fprintf(stderr, "faultd: %s\n", e.msg);
        return 1;
    }
    cli_setup_node(&s, n, "faultd", 0);
    int64_t(*line)[2] = node_scratch(n, "line", FAULTS_LINE_BYTES, &e);
    if (!line || faults_init(&d.f, &s, line, &e) < 0) {
        fprintf(stderr, "faultd: %s\n", e.msg);
        return 1;
    }
    d.cmds = node_scratch(n, "cmds", FAULTCMD_LOG_BYTES, &e);
    if (!d.cmds || (manual && faultcmd_script_load(&d.script, manual, s.bench.frame_hz, &e) < 0)) {
        fprintf(stderr, "faultd: %s\n", e.msg);
        return 1;
    }
    if (!(d.sw = calloc(n->horizon, sizeof *d.sw))) {
        fprintf(stderr, "faultd: out of memory\n");
        return 1;
    }
    int64_t k = node_restore(n, &d.f.s, sizeof d.f.s, &e);
    if (k < 0) {
        fprintf(stderr, "faultd: %s\n", e.msg);
        return 1;
    }
    static struct faultlcm flcm;
    if ((!url || strcmp(url, "none")) &&
        faultlcm_start(&flcm, url, c.instance, s.bench.frame_hz, d.cmds, &e) < 0)
        fprintf(stderr, "faultd: warning: %s\n", e.msg);
    d.first = k;
    long ran = 0;
    for (; (k = node_next(n, k)) >= 0; k = n->batch_last + 1) {
        if (run_batch(&d, k, n->batch_last) < 0)
            break;
        node_commit(n, &d.f.s, n->batch_last);
        ran += n->batch_last - k + 1;
        if (c.ticks > 0 && ran >= c.ticks)
            break;
    }
    faultlcm_stop(&flcm);
    if (flcm.received)
        fprintf(stderr, "faultd: %llu manual fault commands received, %llu refused, %llu "
                        "dropped for a full log\n",
                (unsigned long long)flcm.received, (unsigned long long)flcm.refused,
                (unsigned long long)flcm.full);
    faultcmd_script_free(&d.script);
    node_close(n);
    free(d.sw);
    return 0;
}
