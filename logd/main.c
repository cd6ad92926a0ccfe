/* logd: records every ring of a bench to an LCM event log (run.lcm), and publishes
 * decimated live telemetry over LCM: the logger (logd/logger.h) as a daemon. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "logd/logger.h"
#include "node/cli.h"
#include "node/daemon.h"

int main(int argc, char **argv)
{
    const char *out = NULL, *url = NULL, *hz = "50";
    const struct cli_opt own[] = {
        {"out", "  -o, --out FILE         the LCM log to write (required)", &out},
        {"lcm-url", "  --lcm-url URL          telemetry over LCM (default $LCM_DEFAULT_URL, or\n"
                    "                         udpm://239.255.76.67:7667?ttl=0; \"none\": off)",
         &url},
        {"telemetry-hz", "  --telemetry-hz N       rate of the telemetry (default 50)", &hz},
        {NULL, NULL, NULL}};
    struct cli c;
    if (cli_parse(&c, argc, argv, "logd",
                  "Records every ring of the bench to an LCM event log (run.lcm), never slowing\n"
                  "the loop, and publishes decimated telemetry on LCM channels\n"
                  "hil.<instance>.state, .ctrl and .event.",
                  own))
        return 1;
    if (!out) {
        fprintf(stderr, "logd: --out FILE is required\n");
        return 1;
    }
    static struct scenario s;
    if (cli_scenario(&c, "logd", &s))
        return 1;
    if (!s.logd.telemetry)
        url = "none"; /* [logd] telemetry = off: nothing for other users to read */
    daemon_signals();
    struct logd_cfg cfg = {.instance = c.instance,
                           .out = out,
                           .s = &s,
                           .lcm_url = url,
                           .telemetry_hz = atof(hz),
                           .stop = &daemon_stop};
    static struct logd L;
    struct hb_err e = {0};
    if (logd_open(&L, &cfg, &e) < 0) {
        logd_close(&L, -1);
        if (L.log_failed)
            return daemon_fatal("logd", e.msg);
        fprintf(stderr, "logd: %s\n", e.msg);
        return 1;
    }
    int rc = logd_run(&L);
    /* The first error is the one to tell: what close meets after it follows from it. */
    struct hb_err first = L.err;
    int rc2 = logd_close(&L, rc);
    if (rc == 0 || rc == -ECANCELED) {
        rc = rc2;
        first = L.err;
    }
    if (rc < 0 && rc != -ECANCELED) {
        if (L.log_failed)
            return daemon_fatal("logd", first.msg);
        fprintf(stderr, "logd: %s\n", first.msg[0] ? first.msg : strerror(-rc));
        return 1;
    }
    return 0;
}
