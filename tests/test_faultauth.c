/* Manual fault commands are the bench owner's only (msg/faultlcm.h), checked on a
 * running bench against senders that are not ours:
 * - a second local user (nobody) running `hil fault`: refused, it cannot read the run's
 *   key;
 * - raw UDP datagrams in LCM's own wire format (its small-message header, written here
 *   from LCM's protocol document, not with LCM), sent as that user: a command with no
 *   MAC, one with a wrong MAC, and a byte-for-byte copy of a genuine command captured
 *   off the wire. faultd drops all three and says so in its log;
 * - the owner's `hil fault` with values faultd would clip or refuse (nan, inf, 1e300,
 *   p = 5): refused before they are sent, with the scope's messages;
 * - the owner's genuine command: taken, answered, applied.
 * Afterwards run.lcm, read with the bench's reader, holds exactly the genuine command's
 * event and nothing of the others. */
#include <arpa/inet.h>
#include <errno.h>
#include <jansson.h>
#include <lcm/lcm.h>
#include <netinet/in.h>
#include <pwd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "msg/faultlcm.h"
#include "runlog/runlog.h"
#include "hil_faultcmd_t.h"
#include "tests/check.h"
#include "harness/proc.h"

static char instance[64], out[128], logpath[200], hil[300];
static char log_[16384];

/* LCM's default multicast group and port (lcm_create(NULL) without LCM_DEFAULT_URL). */
#define GROUP "239.255.76.67"
#define PORT 7667

/* One LCM small message: "LC02", a sequence number (both big-endian), the channel and
 * its NUL, the payload. */
static int raw_send(const char *channel, const void *payload, size_t n, uint32_t seqno)
{
    uint8_t b[1024];
    size_t cl = strlen(channel) + 1;
    if (8 + cl + n > sizeof b)
        return -1;
    uint32_t magic = htonl(0x4c433032), s = htonl(seqno);
    memcpy(b, &magic, 4);
    memcpy(b + 4, &s, 4);
    memcpy(b + 8, channel, cl);
    memcpy(b + 8 + cl, payload, n);
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0)
        return -1;
    unsigned char ttl = 0;
    setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl);
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_port = htons(PORT)};
    inet_pton(AF_INET, GROUP, &a.sin_addr);
    ssize_t w = sendto(fd, b, 8 + cl + n, 0, (struct sockaddr *)&a, sizeof a);
    close(fd);
    return w == (ssize_t)(8 + cl + n) ? 0 : -1;
}

/* A child that becomes nobody and sends payload raw: another local user. */
static int send_as_nobody(const char *channel, const void *payload, size_t n, uint32_t seqno)
{
    struct passwd *pw = getpwnam("nobody");
    if (!pw)
        return -1;
    pid_t p = fork();
    if (p == 0) {
        if (setgid(pw->pw_gid) < 0 || setuid(pw->pw_uid) < 0)
            _exit(3);
        _exit(raw_send(channel, payload, n, seqno) == 0 ? 0 : 4);
    }
    int st;
    waitpid(p, &st, 0);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

/* A child that becomes nobody, listens on LCM's group for secs and writes to fd how
 * many datagrams on channels of prefix it saw: what another local user can read. */
static pid_t listen_as_nobody(const char *prefix, double secs, int fd)
{
    pid_t p = fork();
    if (p)
        return p;
    struct passwd *pw = getpwnam("nobody");
    if (!pw || setgid(pw->pw_gid) < 0 || setuid(pw->pw_uid) < 0)
        _exit(3);
    int s = socket(AF_INET, SOCK_DGRAM, 0);
    int one = 1;
    setsockopt(s, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_port = htons(PORT)};
    struct ip_mreq mr = {.imr_interface.s_addr = htonl(INADDR_ANY)};
    inet_pton(AF_INET, GROUP, &mr.imr_multiaddr);
    if (s < 0 || bind(s, (struct sockaddr *)&a, sizeof a) < 0 ||
        setsockopt(s, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mr, sizeof mr) < 0)
        _exit(4);
    struct timeval tv = {0, 100000};
    setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    long n = 0;
    int64_t end = hb_now_ns() + (int64_t)(secs * 1e9);
    while (hb_now_ns() < end) {
        char b[2048];
        ssize_t r = recv(s, b, sizeof b - 1, 0);
        if (r > 8) {
            b[r] = 0;
            if (!strncmp(b + 8, prefix, strlen(prefix)))
                n++;
        }
    }
    if (write(fd, &n, sizeof n) != sizeof n)
        _exit(5);
    _exit(0);
}

static long heard(pid_t p, int fd)
{
    long n = -1;
    int st;
    waitpid(p, &st, 0);
    if (read(fd, &n, sizeof n) != sizeof n)
        n = -1;
    return n;
}

/* The genuine command's bytes as they crossed LCM. */
static uint8_t captured[256];
static int ncaptured;

static void on_wire(const lcm_recv_buf_t *rb, const char *ch, void *user)
{
    (void)ch;
    (void)user;
    if (!ncaptured && rb->data_size <= sizeof captured) {
        memcpy(captured, rb->data, rb->data_size);
        ncaptured = (int)rb->data_size;
    }
}

static int hil_fault(const char *user, const char *const *args)
{
    char *argv[24];
    int n = 0;
    if (user) {
        argv[n++] = "/usr/sbin/runuser";
        argv[n++] = "-u";
        argv[n++] = (char *)user;
        argv[n++] = "--";
    }
    argv[n++] = hil;
    argv[n++] = "fault";
    for (int i = 0; args[i]; i++)
        argv[n++] = (char *)args[i];
    argv[n++] = "--instance";
    argv[n++] = instance;
    argv[n] = NULL;
    return proc_run(argv, log_, sizeof log_, 20);
}

int main(void)
{
    snprintf(instance, sizeof instance, "tfa%d", (int)getpid());
    snprintf(out, sizeof out, "/tmp/hil-%s", instance);
    snprintf(logpath, sizeof logpath, "/tmp/hil-%s.log", instance);
    proc_bin("hil", hil, sizeof hil);
    char ch[96];
    faultlcm_channel(ch, sizeof ch, instance);

    /* A realtime run: it goes on at the wall clock's pace while the senders act. */
    char *argv[] = {hil, "run", "scenarios/default.ini", "--out", out, "--instance", instance,
                    "--mode", "realtime", "--set", "bench.duration_s=6", "--quiet", NULL};
    unlink(logpath);
    pid_t run = proc_start(argv, logpath);
    char clk[200];
    snprintf(clk, sizeof clk, "/dev/shm/hil.%s.clock", instance);
    int64_t until = hb_now_ns() + 10000000000LL;
    while (access(clk, F_OK) != 0 && hb_now_ns() < until)
        usleep(10000);
    usleep(500000); /* faultd subscribed */

    char prefix[96];
    snprintf(prefix, sizeof prefix, "hil.%s.state", instance);
    int pfd[2];
    CHECK_CASE("not defended, and said so: another local user reads the telemetry") {
        CHECK(pipe(pfd) == 0, "pipe");
        long n = heard(listen_as_nobody(prefix, 1.0, pfd[1]), pfd[0]);
        CHECK(n > 10, "nobody heard %ld datagrams on %s (the listener is what shows that "
                      "[logd] telemetry = off sends none, below)", n, prefix);
    }

    CHECK_CASE("hil status of the running bench: its clock and four participants, as JSON; "
               "another user gets the segment's refusal") {
        char *sargv[] = {hil, "status", "--instance", instance, NULL};
        int st = proc_run(sargv, log_, sizeof log_, 10);
        json_error_t je;
        json_t *o = json_loads(log_, 0, &je);
        json_t *parts = o ? json_object_get(o, "participants") : NULL;
        CHECK(st == 0 && json_array_size(parts) == 4 &&
                  !strcmp(json_string_value(json_object_get(o, "mode")), "realtime") &&
                  json_integer_value(json_object_get(o, "released")) > 0,
              "exit %d:\n%s", st, log_);
        for (size_t i = 0; i < json_array_size(parts); i++) {
            json_t *p = json_array_get(parts, i);
            const char *h = json_string_value(json_object_get(p, "health"));
            CHECK(h && (!strcmp(h, "working") || !strcmp(h, "done")), "%s is %s",
                  json_string_value(json_object_get(p, "name")), h ? h : "?");
        }
        json_decref(o);
        char *nargv[] = {"/usr/sbin/runuser", "-u", "nobody", "--", hil, "status", "--instance",
                         instance, NULL};
        st = proc_run(nargv, log_, sizeof log_, 10);
        CHECK(st == 1 && strstr(log_, "Permission denied"), "as nobody: exit %d:\n%s", st, log_);
    }

    CHECK_CASE("a second local user's hil fault is refused: it cannot read the run's key") {
        CHECK(geteuid() == 0, "this case needs root (to be another user): CI runs as root");
        int st = hil_fault("nobody", (const char *[]){"collision", "on", NULL});
        CHECK(st == 1 && strstr(log_, "only the bench's own user may switch its faults"),
              "exit %d:\n%s", st, log_);
    }

    CHECK_CASE("hil fault refuses values faultd would clip or refuse, with the scope's words") {
        static const struct {
            const char *kind, *value, *says;
        } bad[] = {{"delay", "nan", "not a finite number"},
                   {"noise", "inf", "not a finite number"},
                   {"delay", "1e300", "must be 0..204.7 ms (faultd's delay line)"},
                   {"dropout", "5", "dropout p 5: must be 0..1"},
                   {"saturation", "-1", "must be 0..100 V"}};
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
            int st = hil_fault(NULL, (const char *[]){bad[i].kind, "on", bad[i].value, NULL});
            CHECK(st == 1 && strstr(log_, bad[i].says), "%s on %s: exit %d:\n%s", bad[i].kind,
                  bad[i].value, st, log_);
        }
    }

    CHECK_CASE("the owner's command is taken and answered; the bytes on the wire are kept") {
        lcm_t *l = lcm_create(NULL);
        CHECK(l != NULL, "no LCM");
        lcm_subscription_t *sub = l ? lcm_subscribe(l, ch, on_wire, NULL) : NULL;
        int st = hil_fault(NULL, (const char *[]){"delay", "on", "2.5", NULL});
        CHECK(st == 0 && strstr(log_, "faultd takes it: manual delay on scale 2.5 ms"), "exit %d:\n%s",
              st, log_);
        for (int i = 0; l && i < 100 && !ncaptured; i++)
            lcm_handle_timeout(l, 10);
        CHECK(ncaptured > 0, "the command was not seen on %s", ch);
        if (sub)
            lcm_unsubscribe(l, sub);
        if (l)
            lcm_destroy(l);
    }

    CHECK_CASE("raw datagrams from another user: unsigned, wrongly signed, and a copy of a "
               "genuine command, all dropped") {
        hil_faultcmd_t m = {.seq = faultlcm_next_seq(0) + 1000000000000LL,
                            .kind = SCEN_FAULT_COLLISION,
                            .on = 1};
        uint8_t buf[256];
        int n = hil_faultcmd_t_encode(buf, 0, sizeof buf, &m);
        CHECK(n > 0 && send_as_nobody(ch, buf, (size_t)n, 1) == 0, "unsigned: not sent");
        for (int i = 0; i < 16; i++)
            m.mac[i] = (int8_t)(0x5a ^ i);
        n = hil_faultcmd_t_encode(buf, 0, sizeof buf, &m);
        CHECK(n > 0 && send_as_nobody(ch, buf, (size_t)n, 2) == 0, "forged: not sent");
        CHECK(ncaptured > 0 && send_as_nobody(ch, captured, (size_t)ncaptured, 3) == 0,
              "copy: not sent");
    }

    int st = proc_wait(run, 60);
    proc_slurp(logpath, log_, sizeof log_);

    CHECK_CASE("the run ends well; faultd's log names each dropped command") {
        CHECK(st == 0, "hil run exit %d:\n%s", st, log_);
        char fl[300], flog[8192];
        snprintf(fl, sizeof fl, "%s/faultd.log", out);
        proc_slurp(fl, flog, sizeof flog);
        CHECK(strstr(flog, "dropped a fault command not signed with this run's key") != NULL,
              "faultd.log:\n%s", flog);
        CHECK(strstr(flog, "dropped a copy of a fault command already taken") != NULL,
              "faultd.log:\n%s", flog);
        CHECK(strstr(flog, "2 not signed with the run's key, 1 copies") != NULL, "faultd.log:\n%s",
              flog);
    }

    CHECK_CASE("run.lcm holds the genuine command's event and nothing of the others") {
        char lcm[300];
        snprintf(lcm, sizeof lcm, "%s/run.lcm", out);
        struct runlog l;
        struct hb_err e = {0};
        int rc = runlog_load(&l, lcm, &e);
        CHECK(rc == 0, "%s", e.msg);
        int delay = 0, other = 0;
        for (size_t i = 0; rc == 0 && i < l.n[HIL_MSG_EVENT]; i++) {
            const hil_event_t *ev = &runlog_events(&l)[i];
            if (strncmp((const char *)ev->text, "manual ", 7))
                continue;
            if (!strcmp((const char *)ev->text, "manual delay on scale 2.5 ms"))
                delay++;
            else
                other++;
        }
        CHECK(delay == 1 && other == 0, "%d genuine, %d other manual fault events", delay, other);
        if (rc == 0)
            runlog_free(&l);
    }

    CHECK_CASE("[logd] telemetry = off: another local user hears nothing of the bench") {
        char out2[200], inst2[80];
        snprintf(inst2, sizeof inst2, "%s-quiet", instance);
        snprintf(out2, sizeof out2, "%s-quiet", out);
        snprintf(prefix, sizeof prefix, "hil.%s.", inst2);
        pid_t l = listen_as_nobody(prefix, 4.0, pfd[1]);
        int st2 = proc_hil_run("scenarios/default.ini", out2, inst2,
                               (const char *[]){"--mode", "realtime", "--set", "bench.duration_s=2",
                                                "--set", "logd.telemetry=off", "--quiet", NULL},
                               log_, sizeof log_, 60);
        long n = heard(l, pfd[0]);
        CHECK(st2 == 0, "exit %d:\n%s", st2, log_);
        CHECK(n == 0, "nobody heard %ld datagrams on %s*", n, prefix);
        char rm2[300];
        snprintf(rm2, sizeof rm2, "rm -rf %s", out2);
        if (system(rm2) != 0)
            fprintf(stderr, "could not remove %s\n", out2);
    }

    char rm[400];
    snprintf(rm, sizeof rm, "rm -rf %s %s", out, logpath);
    if (system(rm) != 0)
        fprintf(stderr, "could not remove %s\n", out);
    return check_done();
}
