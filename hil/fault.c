/* hil fault: switch a manual fault of a running bench from the command line, as hil
 * scope's buttons do: one hil_faultcmd_t on LCM channel hil.<instance>.fault, signed
 * with the run's key, and faultd's answer on hil.<instance>.fault.ack
 * (msg/faultlcm.h). The key is in the bench's clock, which only the bench's user
 * can open: that is what makes the command the owner's. */
#include <errno.h>
#include <getopt.h>
#include <lcm/lcm.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/timeutil.h"
#include "msg/faultmsg.h"
#include "msg/faultlcm.h"
#include "hil/commands.h"
#include "shm/clock.h"

/* How long faultd has to answer: its LCM thread answers on receipt, not at a tick. */
#define ANSWER_NS 2000000000LL

static void usage(FILE *f)
{
    fprintf(f,
            "usage: hil fault KIND on|off [VALUE] [--channel motor|scale|both] [--instance NAME]\n"
            "                 [--lcm URL]\n\n"
            "  KIND     collision, saturation, encoder_loss, delay, noise, dropout, stuck\n"
            "  VALUE    delay: ms; noise: sigma in um; dropout: p (0..1); saturation: limit in V\n"
            "  --channel  feedback faults: which encoder (default: delay the scale, else both)\n"
            "  --instance the bench (default hil); --lcm the LCM URL (default $LCM_DEFAULT_URL)\n\n"
            "Only the bench's own user can send it: the command is signed with the run's key,\n"
            "which is in the bench's clock. faultd answers at once, applies it at its next\n"
            "tick and records it in run.lcm as an event. Exit status 0 when faultd took it.\n"
            "example: hil fault delay on 2.5     hil fault collision on\n");
}

struct answer {
    struct auth *auth;
    int64_t seq;
    bool got;
    int status;
    char text[200];
    unsigned long forged;
};

static void on_ack(const lcm_recv_buf_t *rb, const char *ch, const hil_faultack_t *m, void *user)
{
    (void)rb;
    (void)ch;
    struct answer *a = user;
    if (!faultlcm_verify_ack(a->auth, m)) {
        a->forged++; /* not faultd's: it is not signed with the run's key */
        return;
    }
    if (m->seq != a->seq || a->got)
        return;
    a->got = true;
    a->status = m->status;
    snprintf(a->text, sizeof a->text, "%s", m->text ? m->text : "");
}

/* The run's key and frame rate, from the bench's clock. Returns 0, or 1 after saying
 * why not. */
static int bench_key(const char *instance, uint8_t key[SHM_CLOCK_KEY_BYTES], uint32_t *frame_hz)
{
    struct hil_err e = {0};
    char name[SHM_NAME_MAX];
    if (shm_name(name, sizeof name, instance, "clock", &e) < 0) {
        fprintf(stderr, "hil fault: --instance %s: %s\n", instance, e.msg);
        return 1;
    }
    struct shm_clock c;
    int rc = shm_clock_attach(&c, name, &e);
    if (rc == -ENOENT) {
        fprintf(stderr, "hil fault: no bench '%s' is running (no /dev/shm%s)\n", instance, name);
        return 1;
    }
    if (rc == -EPERM || rc == -EACCES) {
        fprintf(stderr, "hil fault: only the bench's own user may switch its faults: %s\n", e.msg);
        return 1;
    }
    if (rc < 0) {
        fprintf(stderr, "hil fault: %s\n", e.msg);
        return 1;
    }
    shm_clock_key(&c, key);
    *frame_hz = c.h->frame_hz;
    shm_clock_close(&c);
    return 0;
}

int hil_cmd_fault(int argc, char **argv)
{
    static const struct option opts[] = {{"channel", required_argument, 0, 'c'},
                                         {"instance", required_argument, 0, 'i'},
                                         {"lcm", required_argument, 0, 'l'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *instance = "hil", *url = NULL, *channel = NULL;
    /* A negative VALUE ("saturation on -1") is a VALUE, not an option: taken out before
     * getopt sees it, so that the check below can say what is wrong with it. */
    const char *negative = NULL;
    char *args[64];
    int n = 0;
    for (int i = 0; i < argc && n < 63; i++) {
        char *end;
        bool opt_value = i > 0 && (!strcmp(argv[i - 1], "-c") || !strcmp(argv[i - 1], "-i") ||
                                   !strcmp(argv[i - 1], "-l") || !strcmp(argv[i - 1], "--channel") ||
                                   !strcmp(argv[i - 1], "--instance") ||
                                   !strcmp(argv[i - 1], "--lcm"));
        if (i > 0 && !negative && !opt_value && argv[i][0] == '-' && argv[i][1] &&
            (strtod(argv[i], &end), *end == 0)) {
            negative = argv[i];
            continue;
        }
        args[n++] = argv[i];
    }
    args[n] = NULL;
    argc = n;
    argv = args;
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
    const char *value = nargs == 3 ? argv[optind + 2] : NULL;
    if (negative && nargs == 2) {
        value = negative;
        nargs = 3;
    }
    if (nargs < 2 || nargs > 3 || (negative && value != negative)) {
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
    bool valued = cmd.kind == SCEN_FAULT_DELAY || cmd.kind == SCEN_FAULT_NOISE ||
                  cmd.kind == SCEN_FAULT_DROPOUT || cmd.kind == SCEN_FAULT_SATURATION;
    double v = 0;
    if (nargs == 3) {
        char *end;
        v = strtod(value, &end);
        if (*end || end == value) {
            fprintf(stderr, "hil fault: '%s' is not a number\n", value);
            return 1;
        }
        if (!valued || !cmd.on) {
            fprintf(stderr, "hil fault: %s %s takes no VALUE\n", kind, st);
            return 1;
        }
    } else if (cmd.on && valued) {
        fprintf(stderr, "hil fault: %s on needs a VALUE (%s)\n", kind,
                cmd.kind == SCEN_FAULT_DELAY   ? "ms"
                : cmd.kind == SCEN_FAULT_NOISE ? "sigma in um"
                : cmd.kind == SCEN_FAULT_DROPOUT ? "p, 0..1"
                                                 : "limit in V");
        return 1;
    }
    char err[160];
    /* What needs no bench first (the delay line's length does: its frame rate). */
    if (cmd.on && valued && faultcmd_value(&cmd, v, 0, err, sizeof err) < 0) {
        fprintf(stderr, "hil fault: %s\n", err);
        return 1;
    }
    uint8_t key[SHM_CLOCK_KEY_BYTES];
    uint32_t frame_hz = 0;
    if (bench_key(instance, key, &frame_hz))
        return 1;
    /* The page's and this command's units, with the page's messages; the message carries
     * SI. Checked here, so that what faultd would clip is refused before it goes. */
    if (cmd.on && valued && faultcmd_value(&cmd, v, frame_hz, err, sizeof err) < 0) {
        fprintf(stderr, "hil fault: %s\n", err);
        return 1;
    }
    struct auth auth;
    if (auth_init(&auth, key) < 0) {
        fprintf(stderr, "hil fault: libcrypto has no HMAC-SHA256\n");
        return 1;
    }
    int rc = 1;
    lcm_t *lcm = lcm_create(url);
    if (!lcm) {
        fprintf(stderr, "hil fault: LCM URL %s did not open\n", url ? url : "(default)");
        auth_free(&auth);
        return 1;
    }
    char ch[96], ack_ch[104];
    faultlcm_channel(ch, sizeof ch, instance);
    faultlcm_ack_channel(ack_ch, sizeof ack_ch, instance);
    hil_faultcmd_t m = {.seq = faultlcm_next_seq(0),
                        .kind = (int8_t)cmd.kind,
                        .on = cmd.on,
                        .channel = (int8_t)cmd.channel,
                        .value = cmd.value};
    faultlcm_sign_cmd(&auth, &m);
    struct answer a = {.auth = &auth, .seq = m.seq};
    /* Subscribed before the command goes: the answer can come back at once. */
    hil_faultack_t_subscription_t *sub = hil_faultack_t_subscribe(lcm, ack_ch, on_ack, &a);
    if (!sub || hil_faultcmd_t_publish(lcm, ch, &m) < 0) {
        fprintf(stderr, "hil fault: publishing on %s failed\n", ch);
        goto out;
    }
    int64_t until = hil_now_ns() + ANSWER_NS;
    struct pollfd pfd = {.fd = lcm_get_fileno(lcm), .events = POLLIN};
    while (!a.got) {
        int64_t left = until - hil_now_ns();
        if (left <= 0)
            break;
        int n = poll(&pfd, 1, (int)(left / 1000000) + 1);
        if (n > 0 && lcm_handle(lcm) < 0)
            break;
        if (n < 0 && errno != EINTR)
            break;
    }
    if (!a.got) {
        fprintf(stderr, "hil fault: no answer from faultd of bench '%s' within %lld s on %s "
                        "(its faultd.log says why)%s\n",
                instance, ANSWER_NS / 1000000000, ack_ch,
                a.forged ? "; answers not signed with the run's key were ignored" : "");
        goto out;
    }
    if (a.status == FAULTACK_REFUSED) {
        fprintf(stderr, "hil fault: faultd %s\n", a.text);
        goto out;
    }
    printf("hil fault: faultd takes it: %s\n", a.text);
    rc = 0;
out:
    if (sub)
        hil_faultack_t_unsubscribe(lcm, sub);
    lcm_destroy(lcm);
    auth_free(&auth);
    return rc;
}
