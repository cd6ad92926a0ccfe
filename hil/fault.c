/* hil fault: switch a manual fault of a running bench from the command line, as hil
 * scope's buttons do: one hil_faultcmd_t on LCM channel hil.<instance>.fault, signed
 * with the run's key, and faultd's answer on hil.<instance>.fault.ack
 * (msg/faultlcm.h). The key is in the bench's clock, which only the bench's user
 * can open: that is what makes the command the owner's. */
#include <errno.h>
#include <lcm/lcm.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/cliopt.h"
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
    struct hb_err e = {0};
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

/* The command line: KIND on|off [VALUE] and the options. */
struct args {
    const char *instance, *url, *channel;
    const char *kind, *st, *value; /* value: NULL without */
};

/* Takes a negative VALUE ("saturation on -1") out of argv into *negative before the
 * option parser sees it: it is a VALUE, not an option, and the check of VALUE says what
 * is wrong with it. args (64) gets the rest, NULL-terminated. Returns their count. */
static int take_negative(int argc, char **argv, char **args, const char **negative)
{
    *negative = NULL;
    int n = 0;
    for (int i = 0; i < argc && n < 63; i++) {
        char *end;
        /* the value of an option that takes one */
        const char *prev = i > 0 ? argv[i - 1] : "";
        bool opt_value = !strcmp(prev, "-c") || !strcmp(prev, "-i") || !strcmp(prev, "-l") ||
                         !strcmp(prev, "--channel") || !strcmp(prev, "--instance") ||
                         !strcmp(prev, "--lcm");
        if (i > 0 && !*negative && !opt_value && argv[i][0] == '-' && argv[i][1] &&
            (strtod(argv[i], &end), *end == 0)) {
            *negative = argv[i];
            continue;
        }
        args[n++] = argv[i];
    }
    args[n] = NULL;
    return n;
}

/* The command line into a. Returns 0, 1 after printing a usage error, or 2 for --help
 * (printed). */
static int parse_args(int argc, char **argv, struct args *a)
{
    *a = (struct args){.instance = "hil"};
    const struct cliopt opts[] = {{"channel", 'c', CLIOPT_STR, &a->channel, NULL, NULL},
                                  {"instance", 'i', CLIOPT_STR, &a->instance, NULL, NULL},
                                  {"lcm", 'l', CLIOPT_STR, &a->url, NULL, NULL},
                                  {0}};
    const char *negative;
    char *args[64];
    argc = take_negative(argc, argv, args, &negative);
    argv = args;
    int first = cliopt_parse("hil fault", argc, argv, opts, usage);
    if (first < 0)
        return first == CLIOPT_HELP ? 2 : 1;
    int nargs = argc - first;
    a->value = nargs == 3 ? argv[first + 2] : NULL;
    if (negative && nargs == 2) {
        a->value = negative;
        nargs = 3;
    }
    if (nargs < 2 || nargs > 3 || (negative && a->value != negative)) {
        usage(stderr);
        return 1;
    }
    a->kind = argv[first];
    a->st = argv[first + 1];
    return 0;
}

/* Whether a fault of this kind takes a VALUE when it is switched on. */
static bool valued(int kind)
{
    return kind == SCEN_FAULT_DELAY || kind == SCEN_FAULT_NOISE || kind == SCEN_FAULT_DROPOUT ||
           kind == SCEN_FAULT_SATURATION;
}

/* The command a asks for, into cmd, VALUE into *v (0 without), with every check that
 * needs no bench (the delay line's length does: its frame rate). Returns 0, or -1
 * after saying why. */
static int parse_command(const struct args *a, struct faultcmd *cmd, double *v)
{
    *cmd = (struct faultcmd){.kind = faultcmd_kind_parse(a->kind), .on = !strcmp(a->st, "on")};
    if (cmd->kind < 0) {
        fprintf(stderr, "hil fault: '%s': expected collision, saturation, encoder_loss, delay, "
                        "noise, dropout or stuck\n", a->kind);
        return -1;
    }
    if (strcmp(a->st, "on") && strcmp(a->st, "off")) {
        fprintf(stderr, "hil fault: '%s': expected on or off\n", a->st);
        return -1;
    }
    if (a->channel && (cmd->channel = faultcmd_channel_parse(a->channel)) < 0) {
        fprintf(stderr, "hil fault: --channel %s: expected motor, scale or both\n", a->channel);
        return -1;
    }
    *v = 0;
    if (a->value) {
        char *end;
        *v = strtod(a->value, &end);
        if (*end || end == a->value) {
            fprintf(stderr, "hil fault: '%s' is not a number\n", a->value);
            return -1;
        }
        if (!valued(cmd->kind) || !cmd->on) {
            fprintf(stderr, "hil fault: %s %s takes no VALUE\n", a->kind, a->st);
            return -1;
        }
    } else if (cmd->on && valued(cmd->kind)) {
        fprintf(stderr, "hil fault: %s on needs a VALUE (%s)\n", a->kind,
                cmd->kind == SCEN_FAULT_DELAY   ? "ms"
                : cmd->kind == SCEN_FAULT_NOISE ? "sigma in um"
                : cmd->kind == SCEN_FAULT_DROPOUT ? "p, 0..1"
                                                 : "limit in V");
        return -1;
    }
    char err[160];
    if (cmd->on && valued(cmd->kind) && faultcmd_value(cmd, *v, 0, err, sizeof err) < 0) {
        fprintf(stderr, "hil fault: %s\n", err);
        return -1;
    }
    return 0;
}

/* Handles LCM until faultd's answer is in ans, or ANSWER_NS have passed. */
static void wait_answer(lcm_t *lcm, struct answer *ans)
{
    int64_t until = hb_now_ns() + ANSWER_NS;
    struct pollfd pfd = {.fd = lcm_get_fileno(lcm), .events = POLLIN};
    while (!ans->got) {
        int64_t left = until - hb_now_ns();
        if (left <= 0)
            break;
        int n = poll(&pfd, 1, (int)(left / 1000000) + 1);
        if (n > 0 && lcm_handle(lcm) < 0)
            break;
        if (n < 0 && errno != EINTR)
            break;
    }
}

/* Sends cmd, signed with auth, on the bench's fault channel, and waits for faultd's
 * signed answer. Returns 0 when faultd took it, or 1 after saying why not. */
static int send_command(const struct args *a, const struct faultcmd *cmd, struct auth *auth)
{
    lcm_t *lcm = lcm_create(a->url);
    if (!lcm) {
        fprintf(stderr, "hil fault: LCM URL %s did not open\n", a->url ? a->url : "(default)");
        return 1;
    }
    int rc = 1;
    char ch[96], ack_ch[104];
    faultlcm_channel(ch, sizeof ch, a->instance);
    faultlcm_ack_channel(ack_ch, sizeof ack_ch, a->instance);
    hil_faultcmd_t m = {.seq = faultlcm_next_seq(0),
                        .kind = (int8_t)cmd->kind,
                        .on = cmd->on,
                        .channel = (int8_t)cmd->channel,
                        .value = cmd->value};
    faultlcm_sign_cmd(auth, &m);
    struct answer ans = {.auth = auth, .seq = m.seq};
    /* Subscribed before the command goes: the answer can come back at once. */
    hil_faultack_t_subscription_t *sub = hil_faultack_t_subscribe(lcm, ack_ch, on_ack, &ans);
    if (!sub || hil_faultcmd_t_publish(lcm, ch, &m) < 0) {
        fprintf(stderr, "hil fault: publishing on %s failed\n", ch);
        goto out;
    }
    wait_answer(lcm, &ans);
    if (!ans.got) {
        fprintf(stderr, "hil fault: no answer from faultd of bench '%s' within %lld s on %s "
                        "(its faultd.log says why)%s\n",
                a->instance, ANSWER_NS / 1000000000, ack_ch,
                ans.forged ? "; answers not signed with the run's key were ignored" : "");
        goto out;
    }
    if (ans.status == FAULTACK_REFUSED) {
        fprintf(stderr, "hil fault: faultd %s\n", ans.text);
        goto out;
    }
    printf("hil fault: faultd takes it: %s\n", ans.text);
    rc = 0;
out:
    if (sub)
        hil_faultack_t_unsubscribe(lcm, sub);
    lcm_destroy(lcm);
    return rc;
}

int hil_cmd_fault(int argc, char **argv)
{
    struct args a;
    int pa = parse_args(argc, argv, &a);
    if (pa)
        return pa == 2 ? 0 : 1;
    struct faultcmd cmd;
    double v;
    if (parse_command(&a, &cmd, &v) < 0)
        return 1;
    uint8_t key[SHM_CLOCK_KEY_BYTES];
    uint32_t frame_hz = 0;
    if (bench_key(a.instance, key, &frame_hz))
        return 1;
    /* The page's and this command's units, with the page's messages; the message carries
     * SI. Checked here, so that what faultd would clip is refused before it goes. */
    char err[160];
    if (cmd.on && valued(cmd.kind) && faultcmd_value(&cmd, v, frame_hz, err, sizeof err) < 0) {
        fprintf(stderr, "hil fault: %s\n", err);
        return 1;
    }
    struct auth auth;
    if (auth_init(&auth, key) < 0) {
        fprintf(stderr, "hil fault: libcrypto has no HMAC-SHA256\n");
        return 1;
    }
    int rc = send_command(&a, &cmd, &auth);
    auth_free(&auth);
    return rc;
}
