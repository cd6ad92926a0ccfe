/* faultd: fault and delay injection on both paths of the loop (faultd/faults.h).
 * cmd -> faults -> drive, state -> faults -> fb; every fault switching on or off is
 * an event. Manual faults (faultd/faultcmd.h) come from LCM (faultd/faultlcm.h) and
 * from a replay script. */
#include <stdio.h>
#include <string.h>

#include "faultd/faultcmd.h"
#include "faultd/faultlcm.h"
#include "faultd/faults.h"
#include "node/cli.h"
#include "node/daemon.h"
#include "node/node.h"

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
    struct node n;
    struct node_in in_cmd, in_state;
    struct node_out out_drive, out_fb;
    if (node_open(&n, "faultd", c.instance, &daemon_stop, &e) < 0 ||
        node_input(&n, &in_cmd, "cmd", &e) < 0 || node_input(&n, &in_state, "state", &e) < 0 ||
        node_output(&n, &out_drive, "drive", &e) < 0 || node_output(&n, &out_fb, "fb", &e) < 0) {
        fprintf(stderr, "faultd: %s\n", e.msg);
        return 1;
    }
    cli_setup_node(&s, &n, "faultd", 0);
    static struct faults f;
    int64_t(*line)[2] = node_scratch(&n, "line", FAULTS_LINE_BYTES, &e);
    if (!line || faults_init(&f, &s, line, &e) < 0) {
        fprintf(stderr, "faultd: %s\n", e.msg);
        return 1;
    }
    static struct faultcmd_script script;
    struct faultcmd_log *cmds = node_scratch(&n, "cmds", FAULTCMD_LOG_BYTES, &e);
    if (!cmds || (manual && faultcmd_script_load(&script, manual, s.bench.frame_hz, &e) < 0)) {
        fprintf(stderr, "faultd: %s\n", e.msg);
        return 1;
    }
    int64_t k = node_restore(&n, &f.s, sizeof f.s, &e);
    if (k < 0) {
        fprintf(stderr, "faultd: %s\n", e.msg);
        return 1;
    }
    static struct faultlcm flcm;
    if ((!url || strcmp(url, "none")) &&
        faultlcm_start(&flcm, url, c.instance, s.bench.frame_hz, cmds, &e) < 0)
        fprintf(stderr, "faultd: warning: %s\n", e.msg);
    const int64_t first = k;
    long ran = 0;
    for (; (k = node_next(&n, k)) >= 0; k++) {
        enum { MAXEV = SCEN_MAX_FAULTS + 4 * FAULTS_KINDS };
        struct faults_event ev[MAXEV];
        int nev = faults_update(&f, k, ev, MAXEV);
        nev += faultcmd_script_take(&script, &f, k, ev + nev, MAXEV - nev);
        nev += faultcmd_log_take(cmds, &f, k, n.restarted && k == first, ev + nev, MAXEV - nev);
        for (int i = 0; i < nev; i++)
            node_event(&n, k, HIL_EV_FAULT, ev[i].on, ev[i].value, "%s", ev[i].text);
        hil_cmd_t cmd = {.tick = k}; /* nothing ever came: drive off */
        if (node_read(&n, &in_cmd, k, &cmd) < 0)
            break;
        hil_drive_t drive;
        faults_cmd(&f, k, &cmd, &drive);
        if (node_publish(&n, &out_drive, k, &drive) < 0)
            break;
        hil_state_t st;
        int rs = node_read(&n, &in_state, k, &st);
        if (rs < 0)
            break;
        hil_fb_t fb;
        if (rs != NODE_NONE) {
            faults_fb(&f, k, &st, &fb);
            if (node_publish(&n, &out_fb, k, &fb) < 0)
                break;
        }
        node_commit(&n, &f.s, k);
        if (c.ticks > 0 && ++ran >= c.ticks)
            break;
    }
    faultlcm_stop(&flcm);
    if (flcm.received)
        fprintf(stderr, "faultd: %llu manual fault commands received, %llu refused, %llu "
                        "dropped for a full log\n",
                (unsigned long long)flcm.received, (unsigned long long)flcm.refused,
                (unsigned long long)flcm.full);
    faultcmd_script_free(&script);
    node_close(&n);
    return 0;
}
