/* hil fault: switch a manual fault of a running bench from the command line, as hil
 * scope's buttons do: one hil_faultcmd_t on LCM channel hil.<instance>.fault, which
 * faultd applies at its next tick (faultd/faultcmd.h). */
#include <getopt.h>
#include <lcm/lcm.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "faultd/faultcmd.h"
#include "faultd/faultlcm.h"
#include "hil/hil.h"
#include "hil_faultcmd_t.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: hil fault KIND on|off [VALUE] [--channel motor|scale|both] [--instance NAME]\n"
            "                 [--lcm URL]\n\n"
            "  KIND     collision, saturation, encoder_loss, delay, noise, dropout, stuck\n"
            "  VALUE    delay: ms; noise: sigma in um; dropout: p (0..1); saturation: limit in V\n"
            "  --channel  feedback faults: which encoder (default: delay the scale, else both)\n"
            "  --instance the bench (default hil); --lcm the LCM URL (default $LCM_DEFAULT_URL)\n\n"
            "faultd applies it at its next tick and records it in run.lcm as an event.\n"
            "example: hil fault delay on 2.5     hil fault collision on\n");
}

int hil_cmd_fault(int argc, char **argv)
{
    static const struct option opts[] = {{"channel", required_argument, 0, 'c'},
                                         {"instance", required_argument, 0, 'i'},
                                         {"lcm", required_argument, 0, 'l'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *instance = "hil", *url = NULL, *channel = NULL;
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "c:i:l:h", opts, NULL)) != -1) {
        switch (c) {
        case 'c':
            channel = optarg;
            break;
        case 'i':
            instance = optarg;
            break;
        case 'l':
            url = optarg;
            break;
        case 'h':
            usage(stdout);
            return 0;
        default:
            usage(stderr);
            return 1;
        }
    }
    int nargs = argc - optind;
    if (nargs < 2 || nargs > 3) {
        usage(stderr);
        return 1;
    }
    const char *kind = argv[optind], *st = argv[optind + 1];
    struct faultcmd cmd = {.kind = faultcmd_kind_parse(kind), .on = !strcmp(st, "on")};
    if (cmd.kind < 0) {
        fprintf(stderr, "hil fault: '%s': expected collision, saturation, encoder_loss, delay, "
                        "noise, dropout or stuck\n", kind);
        return 1;
    }
    if (strcmp(st, "on") && strcmp(st, "off")) {
        fprintf(stderr, "hil fault: '%s': expected on or off\n", st);
        return 1;
    }
    if (channel && (cmd.channel = faultcmd_channel_parse(channel)) < 0) {
        fprintf(stderr, "hil fault: --channel %s: expected motor, scale or both\n", channel);
        return 1;
    }
    if (nargs == 3) {
        char *end;
        double v = strtod(argv[optind + 2], &end);
        if (*end || end == argv[optind + 2]) {
            fprintf(stderr, "hil fault: '%s' is not a number\n", argv[optind + 2]);
            return 1;
        }
        /* The page's and this command's units; the message carries SI. */
        cmd.value = cmd.kind == SCEN_FAULT_DELAY ? v * 1e-3 : cmd.kind == SCEN_FAULT_NOISE ? v * 1e-6 : v;
    } else if (cmd.on && (cmd.kind == SCEN_FAULT_DELAY || cmd.kind == SCEN_FAULT_NOISE ||
                          cmd.kind == SCEN_FAULT_DROPOUT || cmd.kind == SCEN_FAULT_SATURATION)) {
        fprintf(stderr, "hil fault: %s on needs a VALUE (%s)\n", kind,
                cmd.kind == SCEN_FAULT_DELAY   ? "ms"
                : cmd.kind == SCEN_FAULT_NOISE ? "sigma in um"
                : cmd.kind == SCEN_FAULT_DROPOUT ? "p, 0..1"
                                                 : "limit in V");
        return 1;
    }
    lcm_t *lcm = lcm_create(url);
    if (!lcm) {
        fprintf(stderr, "hil fault: LCM URL %s did not open\n", url ? url : "(default)");
        return 1;
    }
    char ch[96];
    faultlcm_channel(ch, sizeof ch, instance);
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    hil_faultcmd_t m = {.seq = (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec,
                        .kind = (int8_t)cmd.kind,
                        .on = cmd.on,
                        .channel = (int8_t)cmd.channel,
                        .value = cmd.value};
    int rc = hil_faultcmd_t_publish(lcm, ch, &m);
    lcm_destroy(lcm);
    if (rc < 0) {
        fprintf(stderr, "hil fault: publishing on %s failed\n", ch);
        return 1;
    }
    return 0;
}
