/* test_scope_logic: hil scope's logic without a network (scope/live.h, scope/json.h,
 * scope/runs.h, scope/addr.h).
 *
 * What the page is sent is also read back by an independent JSON parser, node's
 * JSON.parse (the page's own), so that a message our writer gets wrong fails here and
 * not only in a browser. tests/scope/test_scope.mjs drives the real thing. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "check.h"
#include "harness/proc.h"
#include "scope/json.h"
#include "scope/live.h"
#include "scope/runs.h"
#include "scope/addr.h"

/* node's JSON.parse of text, then the JavaScript expression expr evaluated on it as m;
 * its printed result in out. Returns the exit status. */
static int node_eval(const char *text, const char *expr, char *out, size_t len)
{
    char path[] = "/tmp/hil-scope-json-XXXXXX";
    int fd = mkstemp(path);
    FILE *f = fdopen(fd, "w");
    fputs(text, f);
    fclose(f);
    char js[1024];
    snprintf(js, sizeof js,
             "const m = JSON.parse(require('fs').readFileSync('%s', 'utf8')); console.log(%s);",
             path, expr);
    int st = proc_run((char *[]){"/usr/bin/env", "node", "-e", js, NULL}, out, len, 30);
    unlink(path);
    size_t n = strlen(out);
    while (n && out[n - 1] == '\n')
        out[--n] = 0;
    return st;
}

static hil_state_t state(int64_t tick, double x)
{
    hil_state_t s = {.tick = tick, .x_table_m = x, .x_motor_m = x + 1e-6, .f_drive_n = 12.5};
    return s;
}

static hil_ctrl_t ctrl(int64_t tick, double x)
{
    hil_ctrl_t c = {.tick = tick, .x_ref_m = x + 2e-5, .fe_m = 2e-5, .u_v = 0.5, .enabled = 1};
    return c;
}


/* Telemetry as logd publishes it: the message's LCM bytes on channel hil.<inst>.<what>. */
static int feed(struct live *l, const char *inst, const char *what, enum hil_msg_kind k,
                const void *msg)
{
    uint8_t buf[512];
    int n = hil_msg_types[k].encode(buf, sizeof buf, msg);
    char ch[128];
    snprintf(ch, sizeof ch, "hil.%s.%s", inst, what);
    return n < 0 ? -EINVAL : live_lcm(l, ch, buf, (size_t)n);
}

int main(void)
{
    static struct live L;
    struct jbuf b = {0};
    char out[65536];

    CHECK_CASE("json: strings are escaped so that JSON.parse gives them back") {
        jbuf_reset(&b);
        const char *s = "quote \" backslash \\ tab\t nl\n bell\a end";
        jbuf_printf(&b, "{\"s\":");
        jbuf_str(&b, s, 200);
        jbuf_printf(&b, ",\"n\":");
        jbuf_num(&b, NAN, 6);
        jbuf_printf(&b, "}");
        int st = node_eval(b.p, "JSON.stringify([m.s, m.n])", out, sizeof out);
        CHECK(st == 0 && !strcmp(out, "[\"quote \\\" backslash \\\\ tab\\t nl\\n bell\\u0007 end\",null]"),
              "node: %d %s", st, out);
    }

    CHECK_CASE("json: a page's flat object is read; nested values, bad literals and junk are "
               "refused") {
        struct jflat o;
        const char *ok = " {\"t\":\"fault\", \"kind\":\"delay\",\"on\":true,\"value\":2.5,"
                         "\"channel\":\"scale\",\"id\":7, \"x\": null}";
        CHECK(jflat_parse(&o, ok, strlen(ok)) == 0, "parse");
        double v;
        bool on;
        CHECK(!strcmp(jflat_str(&o, "kind"), "delay") && jflat_num(&o, "value", &v) == 0 &&
                  v == 2.5 && jflat_bool(&o, "on", &on) == 0 && on,
              "fields");
        CHECK(jflat_num(&o, "kind", &v) == -EINVAL && jflat_num(&o, "nope", &v) == -ENOENT &&
                  jflat_bool(&o, "value", &on) == -EINVAL,
              "types");
        static const char *bad[] = {"{\"a\":{\"b\":1}}", "{\"a\":[1]}", "[1]", "{\"a\":1",
                                    "{\"a\" 1}", "{\"a\":1}x", "{\"a\":\"\\u0041\"}",
                                    "{\"a\":nan}", NULL};
        for (int i = 0; bad[i]; i++) {
            int rc = jflat_parse(&o, bad[i], strlen(bad[i]));
            if (rc == 0 && !strcmp(bad[i], "{\"a\":nan}"))
                rc = jflat_num(&o, "a", &v); /* parses as a literal, is no number */
            CHECK(rc == -EINVAL, "%s accepted", bad[i]);
        }
    }

    CHECK_CASE("live: a tick's state and ctrl make one sample; a state whose ctrl never came is "
               "one without the ctrl's fields; the message parses") {
        live_init(&L, "x");
        hil_figures_t fg = {.tick = 0, .end_tick = 1000, .run_id = 77, .frame_hz = 10000, .mode = 1,
                            .fe_peak_um = NAN, .fe_rms_um = NAN, .table_err_peak_um = NAN,
                            .kill_time_s = NAN};
        hil_state_t s0 = state(0, 0.075), s1 = state(200, 0.0751), s2 = state(400, 0.0752);
        hil_ctrl_t c0 = ctrl(0, 0.075), c2 = ctrl(400, 0.0752);
        live_state(&L, &s0);
        live_ctrl(&L, &c0);
        live_figures(&L, &fg);
        live_state(&L, &s1); /* its ctrl is lost */
        live_state(&L, &s2);
        live_ctrl(&L, &c2);
        hil_event_t ev = {.tick = 300, .code = HIL_EV_FAULT, .on = 1, .value = 0};
        hil_msg_strcpy(ev.source, sizeof ev.source, "faultd");
        hil_msg_strcpy(ev.text, sizeof ev.text, "manual collision on");
        live_event(&L, &ev);
        struct live_client c = {0};
        CHECK(live_client_next(&L, &c, &b) == 1, "a message");
        int st = node_eval(b.p,
                           "JSON.stringify([m.run.frame_hz, m.run.run_id, m.s.length, m.s[0][0], "
                           "m.s[0][1], m.s[1][1], m.s[1][4], m.s[2][0], m.s[0][7], m.ev[0].text, "
                           "m.fig.end_tick, m.fig.fe_peak_um])",
                           out, sizeof out);
        CHECK(st == 0 && !strcmp(out, "[10000,\"77\",3,0,0.07502,null,null,400,256,\"manual "
                                      "collision on\",1000,null]"),
              "node: %d %s", st, out);
        CHECK(live_client_next(&L, &c, &b) == 0, "nothing new: no message");
    }

    CHECK_CASE("live: the history is bounded; a page that falls behind skips ahead and is told "
               "how many it missed") {
        live_init(&L, "x");
        struct live_client c = {0};
        for (int64_t k = 0; k < LIVE_SAMPLES + 500; k++) {
            hil_state_t s = state(k, 0.01);
            hil_ctrl_t t = ctrl(k, 0.01);
            live_state(&L, &s);
            live_ctrl(&L, &t);
        }
        long total = 0, skipped = 0, msgs = 0;
        int64_t first = -1;
        while (live_client_next(&L, &c, &b) == 1 && msgs < 100) {
            char res[256];
            node_eval(b.p, "`${m.s ? m.s.length : 0} ${m.skipped || 0} ${m.s ? m.s[0][0] : -1}`",
                      res, sizeof res);
            long n = 0, sk = 0;
            long long f = -1;
            sscanf(res, "%ld %ld %lld", &n, &sk, &f);
            if (first < 0)
                first = f;
            total += n;
            skipped += sk;
            msgs++;
        }
        CHECK(total == LIVE_SAMPLES && skipped == 500 && first == 500,
              "%ld samples from tick %lld, %ld skipped, in %ld messages", total, (long long)first,
              skipped, msgs);
        CHECK(msgs == (LIVE_SAMPLES + LIVE_MSG_SAMPLES - 1) / LIVE_MSG_SAMPLES,
              "%ld messages of at most %d samples", msgs, LIVE_MSG_SAMPLES);
    }

    CHECK_CASE("live: a new run (ticks back to 0, or another run id) starts an empty history and "
               "its header") {
        live_init(&L, "x");
        struct live_client c = {0};
        hil_figures_t fg = {.run_id = 5, .frame_hz = 1000, .end_tick = 50};
        for (int64_t k = 0; k < 10; k++) {
            hil_state_t s = state(k, 0.01);
            hil_ctrl_t t = ctrl(k, 0.01);
            live_state(&L, &s);
            live_ctrl(&L, &t);
        }
        live_figures(&L, &fg);
        live_client_next(&L, &c, &b);
        uint64_t run = L.run;
        hil_state_t s = state(0, 0.02);
        hil_ctrl_t t = ctrl(0, 0.02);
        live_state(&L, &s);
        live_ctrl(&L, &t);
        CHECK(L.run == run + 1 && L.ax[0].ns == 1, "tick 0 again: run %llu, %llu samples",
              (unsigned long long)L.run, (unsigned long long)L.ax[0].ns);
        live_client_next(&L, &c, &b);
        CHECK(strstr(b.p, "\"run\":{\"n\":") != NULL, "the header: %s", b.p);
        fg.run_id = 6; /* the figures of the run that just began */
        live_figures(&L, &fg);
        CHECK(L.run == run + 1 && L.ax[0].ns == 1, "its figures: the same run");
        fg.run_id = 7;
        live_figures(&L, &fg);
        CHECK(L.run == run + 2 && L.ax[0].ns == 0, "another run id: a new run");
    }

    CHECK_CASE("live, two axes: the further axis's telemetry (y.state, y.ctrl) becomes \"s2\" "
               "with \"axis2\", rows as in \"s\"; other instances, a third axis, malformed "
               "bytes are not taken; a one-axis bench's message has no such keys; the message "
               "parses") {
        live_init(&L, "b");
        for (int64_t k = 0; k <= 400; k += 200) {
            hil_state_t sx = state(k, 0.075 + 1e-3 * (double)k), sy = state(k, 0.5 - 1e-3 * (double)k);
            hil_ctrl_t cx = ctrl(k, 0.075 + 1e-3 * (double)k), cy = ctrl(k, 0.5 - 1e-3 * (double)k);
            sy.flags = HIL_STATE_STUCK;
            CHECK(feed(&L, "b", "state", HIL_MSG_STATE, &sx) == 1 &&
                      feed(&L, "b", "ctrl", HIL_MSG_CTRL, &cx) == 1 &&
                      feed(&L, "b", "y.state", HIL_MSG_STATE, &sy) == 1 &&
                      feed(&L, "b", "y.ctrl", HIL_MSG_CTRL, &cy) == 1,
                  "tick %lld not taken", (long long)k);
            hil_state_t other = state(k, 9);
            CHECK(feed(&L, "b", "z.state", HIL_MSG_STATE, &other) == 0 &&
                      feed(&L, "bb", "y.state", HIL_MSG_STATE, &other) == 0 &&
                      feed(&L, "c", "state", HIL_MSG_STATE, &other) == 0 &&
                      feed(&L, "b", "y.z.state", HIL_MSG_STATE, &other) == 0 &&
                      feed(&L, "b", ".state", HIL_MSG_STATE, &other) == 0 &&
                      feed(&L, "b", "y.drive", HIL_MSG_STATE, &other) == 0,
                  "another bench's, a third axis's or a malformed channel taken");
        }
        CHECK(live_lcm(&L, "hil.b.y.state", "junk", 4) == -EINVAL, "junk bytes");
        hil_event_t ev = hil_event_make(300, HIL_EV_FAULT, true, 0, "faultd", "manual collision on");
        CHECK(feed(&L, "b", "event", HIL_MSG_EVENT, &ev) == 1, "the event");
        CHECK(feed(&L, "b", "y.event", HIL_MSG_EVENT, &ev) == 0, "events are the bench's");
        CHECK(L.ax[0].ns == 3 && L.ax[1].ns == 3 && !strcmp(L.ax[1].name, "y"),
              "%llu and %llu samples, axis '%s'", (unsigned long long)L.ax[0].ns,
              (unsigned long long)L.ax[1].ns, L.ax[1].name);
        struct live_client c = {0};
        CHECK(live_client_next(&L, &c, &b) == 1, "a message");
        int st = node_eval(b.p,
                           "JSON.stringify([m.axis2, m.s.length, m.s2.length, m.s2.map(r => r[0]), "
                           "m.s2[1][1], m.s2[2][3], m.s2[0][7], m.s[1][3], m.ev.length])",
                           out, sizeof out);
        CHECK(st == 0 && !strcmp(out, "[\"y\",3,3,[0,200,400],0.30002,0.1,257,0.275,1]"),
              "node: %d %s", st, out);
        CHECK(live_client_next(&L, &c, &b) == 0, "nothing new");
        hil_state_t sy = state(600, 0.1);
        hil_ctrl_t cy = ctrl(600, 0.1);
        feed(&L, "b", "y.state", HIL_MSG_STATE, &sy);
        feed(&L, "b", "y.ctrl", HIL_MSG_CTRL, &cy);
        CHECK(live_client_next(&L, &c, &b) == 1, "the further axis alone");
        /* (the run header too: no figures have said what the run is) */
        st = node_eval(b.p, "JSON.stringify([Object.keys(m), m.s2.length, m.s2[0][0]])", out, sizeof out);
        CHECK(st == 0 && !strcmp(out, "[[\"t\",\"run\",\"axis2\",\"s2\"],1,600]"), "node: %d %s",
              st, out);

        /* A new run of one axis: the further axis is gone from its messages. */
        uint64_t run = L.run;
        hil_state_t s0 = state(0, 0.075);
        hil_ctrl_t c0 = ctrl(0, 0.075);
        feed(&L, "b", "state", HIL_MSG_STATE, &s0);
        feed(&L, "b", "ctrl", HIL_MSG_CTRL, &c0);
        CHECK(L.run == run + 1 && L.ax[1].ns == 0 && !L.ax[1].name[0], "a new run: run %llu, "
              "%llu samples of '%s'", (unsigned long long)L.run,
              (unsigned long long)L.ax[1].ns, L.ax[1].name);
        CHECK(live_client_next(&L, &c, &b) == 1, "its message");
        st = node_eval(b.p, "JSON.stringify(Object.keys(m))", out, sizeof out);
        CHECK(st == 0 && !strcmp(out, "[\"t\",\"run\",\"s\"]"), "node: %d %s", st, out);

        /* The further axis's ticks starting again start a run too; it may be another axis. */
        feed(&L, "b", "z.state", HIL_MSG_STATE, &s0);
        feed(&L, "b", "z.ctrl", HIL_MSG_CTRL, &c0);
        CHECK(L.run == run + 1 && !strcmp(L.ax[1].name, "z") && L.ax[1].ns == 1,
              "z as this run's further axis: run %llu, '%s'", (unsigned long long)L.run,
              L.ax[1].name);
        hil_state_t s1 = state(200, 0.075);
        feed(&L, "b", "z.state", HIL_MSG_STATE, &s1);
        feed(&L, "b", "z.state", HIL_MSG_STATE, &s0);
        CHECK(L.run == run + 2 && L.ax[0].ns == 0, "z's ticks back to 0: run %llu",
              (unsigned long long)L.run);
    }

    CHECK_CASE("live, two axes: both histories bounded; a page that falls behind gets every "
               "kept sample of both axes, at most LIVE_MSG_SAMPLES of each a message, and is "
               "told how many it missed") {
        live_init(&L, "b");
        struct live_client c = {0};
        int64_t ny = LIVE_SAMPLES + 300;
        for (int64_t k = 0; k < LIVE_SAMPLES + 500; k++) {
            hil_state_t s = state(k, 0.01);
            hil_ctrl_t t = ctrl(k, 0.01);
            live_state(&L, &s);
            live_ctrl(&L, &t);
            if (k < ny) {
                live_axis_state(&L, "y", &s);
                live_axis_ctrl(&L, "y", &t);
            }
        }
        long tot[2] = {0, 0}, skipped = 0, msgs = 0;
        long long first[2] = {-1, -1};
        while (live_client_next(&L, &c, &b) == 1 && msgs < 100) {
            char res[256];
            node_eval(b.p, "`${m.s ? m.s.length : 0} ${m.s2 ? m.s2.length : 0} ${m.skipped || 0} "
                           "${m.s ? m.s[0][0] : -1} ${m.s2 ? m.s2[0][0] : -1}`",
                      res, sizeof res);
            long n0 = 0, n1 = 0, sk = 0;
            long long f0 = -1, f1 = -1;
            sscanf(res, "%ld %ld %ld %lld %lld", &n0, &n1, &sk, &f0, &f1);
            CHECK(n0 <= LIVE_MSG_SAMPLES && n1 <= LIVE_MSG_SAMPLES, "%ld and %ld in one message",
                  n0, n1);
            if (first[0] < 0)
                first[0] = f0;
            if (first[1] < 0)
                first[1] = f1;
            tot[0] += n0;
            tot[1] += n1;
            skipped += sk;
            msgs++;
        }
        CHECK(tot[0] == LIVE_SAMPLES && tot[1] == LIVE_SAMPLES && first[0] == 500 &&
                  first[1] == 300 && skipped == 800,
              "%ld and %ld samples from ticks %lld and %lld, %ld skipped", tot[0], tot[1],
              first[0], first[1], skipped);
    }

    CHECK_CASE("live: fault commands from the page in its units, checked") {
        struct jflat o;
        struct faultcmd fc;
        long id;
        char err[300];
        const char *m = "{\"t\":\"fault\",\"kind\":\"delay\",\"on\":true,\"value\":2.5,\"id\":3}";
        jflat_parse(&o, m, strlen(m));
        CHECK(live_parse_fault(&o, 10000, &fc, &id, err, sizeof err) == 0 && id == 3 &&
                  fc.kind == SCEN_FAULT_DELAY && fabs(fc.value - 2.5e-3) < 1e-15 && fc.on,
              "delay 2.5 ms: %s", err);
        m = "{\"t\":\"fault\",\"kind\":\"noise\",\"on\":true,\"value\":1.5,\"channel\":\"motor\"}";
        jflat_parse(&o, m, strlen(m));
        CHECK(live_parse_fault(&o, 10000, &fc, &id, err, sizeof err) == 0 && id == -1 &&
                  fabs(fc.value - 1.5e-6) < 1e-18 && fc.channel == SCEN_CH_MOTOR,
              "noise 1.5 um on the motor: %s", err);
        static const char *bad[] = {
            "{\"t\":\"fault\",\"kind\":\"bump\",\"on\":true}",
            "{\"t\":\"fault\",\"kind\":\"delay\",\"on\":true}",
            "{\"t\":\"fault\",\"kind\":\"delay\",\"on\":true,\"value\":300}",
            "{\"t\":\"fault\",\"kind\":\"dropout\",\"on\":true,\"value\":1.5}",
            "{\"t\":\"fault\",\"kind\":\"stuck\",\"on\":true,\"channel\":\"left\"}",
            "{\"t\":\"fault\",\"kind\":\"collision\",\"on\":\"yes\"}", NULL};
        for (int i = 0; bad[i]; i++) {
            jflat_parse(&o, bad[i], strlen(bad[i]));
            err[0] = 0;
            CHECK(live_parse_fault(&o, 10000, &fc, &id, err, sizeof err) == -EINVAL && err[0],
                  "%s accepted", bad[i]);
        }
    }

    CHECK_CASE("runs: the run directories under a folder, with their kinds and summaries; paths "
               "outside it, hidden or through a link out are refused") {
        char root[] = "/tmp/hil-scope-runs-XXXXXX";
        CHECK(mkdtemp(root) != NULL, "mkdtemp");
        char p[PATH_MAX + 64], q[PATH_MAX + 64];
        snprintf(p, sizeof p, "%s/a", root);
        mkdir(p, 0755);
        snprintf(p, sizeof p, "%s/a/summary.json", root);
        FILE *f = fopen(p, "w");
        fprintf(f, "{\n  \"fe_peak_um\": 45.9,\n  \"killed\": false\n}\n");
        fclose(f);
        snprintf(p, sizeof p, "%s/a/position.png", root);
        fclose(fopen(p, "w"));
        snprintf(p, sizeof p, "%s/sweep", root);
        mkdir(p, 0755);
        snprintf(p, sizeof p, "%s/sweep/kp=100", root);
        mkdir(p, 0755);
        snprintf(p, sizeof p, "%s/sweep/kp=100/run.lcm", root);
        fclose(fopen(p, "w"));
        snprintf(p, sizeof p, "%s/.hidden", root);
        mkdir(p, 0755);
        snprintf(p, sizeof p, "%s/.hidden/run.lcm", root);
        fclose(fopen(p, "w"));
        snprintf(p, sizeof p, "%s/doc", root);
        mkdir(p, 0755);
        snprintf(p, sizeof p, "%s/doc/doctor.json", root);
        f = fopen(p, "w");
        fprintf(f, "{\"steps\": []}");
        fclose(f);
        snprintf(p, sizeof p, "%s/a/out", root);
        snprintf(q, sizeof q, "/etc/hostname");
        CHECK(symlink(q, p) == 0, "symlink");
        jbuf_reset(&b);
        struct hb_err e;
        CHECK(runs_list(root, &b, &e) == 0, "%s", e.msg);
        int st = node_eval(b.p,
                           "JSON.stringify(m.map(r => [r.path, r.kinds.join('+'), "
                           "r.summary ? r.summary.fe_peak_um : null, r.files.join('+')]))",
                           out, sizeof out);
        CHECK(st == 0 && !strcmp(out, "[[\"a\",\"run\",45.9,\"position.png+summary.json\"],"
                                      "[\"doc\",\"doctor\",null,\"doctor.json\"],"
                                      "[\"sweep/kp=100\",\"run\",null,\"run.lcm\"]]"),
              "node: %d %s", st, out);
        char res[PATH_MAX];
        CHECK(runs_resolve(root, "a/position.png", res, sizeof res) == 0 && strstr(res, "/a/position.png"),
              "a file of a run: %s", res);
        static const char *bad[] = {"../etc/passwd", "a/../../etc/passwd", "/etc/passwd",
                                    ".hidden/run.lcm", "a/./position.png", "a//position.png",
                                    "a/out", NULL};
        for (int i = 0; bad[i]; i++)
            CHECK(runs_resolve(root, bad[i], res, sizeof res) == -EINVAL, "%s not refused",
                  bad[i]);
        CHECK(runs_resolve(root, "a/none.png", res, sizeof res) == -ENOENT, "missing file");
        char cmd[PATH_MAX + 16];
        snprintf(cmd, sizeof cmd, "rm -rf %s", root);
        CHECK(system(cmd) == 0, "cleanup");
    }

    CHECK_CASE("listen addresses: port alone is loopback, brackets for IPv6, every address "
               "spelled out") {
        char h[128];
        int port;
        CHECK(scope_parse_listen("8080", h, sizeof h, &port) == 0 && !strcmp(h, "127.0.0.1") &&
                  port == 8080,
              "8080 -> %s %d", h, port);
        CHECK(scope_parse_listen("[::1]:9000", h, sizeof h, &port) == 0 && !strcmp(h, "::1") &&
                  port == 9000,
              "[::1]:9000 -> %s %d", h, port);
        CHECK(scope_parse_listen("0.0.0.0:80", h, sizeof h, &port) == 0 && h[0] == 0,
              "0.0.0.0: every address");
        CHECK(scope_parse_listen(":0", h, sizeof h, &port) == 0 && h[0] == 0 && port == 0,
              ":0: every address, any port");
        CHECK(scope_parse_listen("::1:80", h, sizeof h, &port) == -EINVAL &&
                  scope_parse_listen("host:", h, sizeof h, &port) == -EINVAL &&
                  scope_parse_listen("h:70000", h, sizeof h, &port) == -EINVAL,
              "bad forms refused");
        CHECK(scope_is_loopback("127.0.0.1") && scope_is_loopback("127.1.2.3") &&
                  scope_is_loopback("::1") && scope_is_loopback("localhost") &&
                  !scope_is_loopback("") && !scope_is_loopback("192.168.1.5") &&
                  !scope_is_loopback("127.example.com"),
              "loopback names");
    }
    CHECK_CASE("Host headers on loopback: exactly the server's address or localhost with its "
               "port; hostile forms (a second host after @, user info, a trailing dot, upper "
               "case, a second or empty port, other spellings of the address) refused") {
        struct scope_hosts h;
        CHECK(scope_hosts_for(&h, "127.0.0.1", 8080) == 0 && h.n == 2, "127.0.0.1: %d names",
              h.n);
        static const char *const good[] = {"127.0.0.1:8080", "localhost:8080", NULL};
        for (int i = 0; good[i]; i++)
            CHECK(scope_hosts_match(&h, good[i]), "%s refused", good[i]);
        static const char *const bad[] = {
            "127.0.0.1:8080@evil.com", "127.0.0.1:8080@evil.com:8080", "evil.com@127.0.0.1:8080",
            "user@127.0.0.1:8080", "user:pw@localhost:8080", "127.0.0.1.:8080",
            "localhost.:8080", "LOCALHOST:8080", "Localhost:8080", "127.0.0.1:8080:8080",
            "127.0.0.1:8080:", "127.0.0.1:", "127.0.0.1", "localhost", ":8080",
            "127.0.0.1:08080", "127.0.0.1:+8080", "127.0.0.1:8080 ", " 127.0.0.1:8080",
            "127.0.0.1:8081", "127.0.0.1:80", "127.0.0.2:8080", "127.1:8080",
            "2130706433:8080", "0x7f.0.0.1:8080", "0177.0.0.1:8080", "127.000.000.001:8080",
            "[127.0.0.1]:8080", "[::1]:8080", "[::ffff:127.0.0.1]:8080", "127.0.0.1:8080/",
            "127.0.0.1:8080#", "127.0.0.1:8080,evil.com", "127.0.0.1%2e:8080",
            "127.0.0.1:8080\r\nX-Evil: 1", "127.0.0.1\t:8080", "", NULL};
        for (int i = 0; bad[i]; i++)
            CHECK(!scope_hosts_match(&h, bad[i]), "'%s' accepted", bad[i]);

        CHECK(scope_hosts_for(&h, "::1", 9000) == 0, "::1");
        CHECK(scope_hosts_match(&h, "[::1]:9000") && scope_hosts_match(&h, "localhost:9000"),
              "[::1]:9000, localhost:9000 refused");
        static const char *const bad6[] = {"::1:9000", "[::1]", "[::1]:9000:9000", "[::1]:",
                                           "[0:0:0:0:0:0:0:1]:9000", "[0::1]:9000",
                                           "[::1%lo]:9000", "[::1%25lo]:9000", "[::1]]:9000",
                                           "[[::1]]:9000", "127.0.0.1:9000", "[::1]:9000@evil.com",
                                           NULL};
        for (int i = 0; bad6[i]; i++)
            CHECK(!scope_hosts_match(&h, bad6[i]), "'%s' accepted on [::1]", bad6[i]);

        /* Port 80 is HTTP's default: a browser sends no port, and either form is ours. */
        CHECK(scope_hosts_for(&h, "127.0.0.1", 80) == 0 && scope_hosts_match(&h, "127.0.0.1") &&
                  scope_hosts_match(&h, "127.0.0.1:80") && scope_hosts_match(&h, "localhost") &&
                  !scope_hosts_match(&h, "127.0.0.1:") && !scope_hosts_match(&h, "localhost:8080"),
              "port 80");
        /* localhost resolves to 127.0.0.1 and ::1 only. */
        CHECK(scope_hosts_for(&h, "127.0.0.2", 8080) == 0 && h.n == 1 &&
                  scope_hosts_match(&h, "127.0.0.2:8080") &&
                  !scope_hosts_match(&h, "localhost:8080") &&
                  !scope_hosts_match(&h, "127.0.0.1:8080"),
              "127.0.0.2: %d names", h.n);
        CHECK(scope_hosts_for(&h, "192.168.1.5", 8080) == -EINVAL &&
                  scope_hosts_for(&h, "localhost", 8080) == -EINVAL &&
                  scope_hosts_for(&h, "127.0.0.1", 0) == -EINVAL &&
                  scope_hosts_for(&h, "127.0.0.1", 65536) == -EINVAL,
              "not loopback, or no port: refused");
    }

    CHECK_CASE("Origin of a WebSocket: http:// and exactly the request's Host; another "
               "scheme, a path, a trailing dot, upper case, a second port refused") {
        const char *host = "127.0.0.1:8080";
        CHECK(scope_origin_is("http://127.0.0.1:8080", host), "the page's own origin refused");
        CHECK(scope_origin_is("http://localhost:8080", "localhost:8080"), "localhost refused");
        CHECK(scope_origin_is("http://[::1]:9000", "[::1]:9000"), "[::1] refused");
        static const char *const bad[] = {
            "https://127.0.0.1:8080", "ws://127.0.0.1:8080", "wss://127.0.0.1:8080",
            "HTTP://127.0.0.1:8080", "http:/127.0.0.1:8080", "http:127.0.0.1:8080",
            "//127.0.0.1:8080", "127.0.0.1:8080", "http://127.0.0.1:8080/",
            "http://127.0.0.1:8080/x", "http://127.0.0.1:8080:8080", "http://127.0.0.1:8081",
            "http://127.0.0.1", "http://localhost:8080", "http://127.0.0.1.:8080",
            "http://user@127.0.0.1:8080", "http://127.0.0.1:8080@evil.com",
            "http://evil.com", "null", "", NULL};
        for (int i = 0; bad[i]; i++)
            CHECK(!scope_origin_is(bad[i], host), "'%s' accepted for Host %s", bad[i], host);
        CHECK(!scope_origin_is("http://", ""), "an empty Host");
    }
    jbuf_free(&b);
    return check_done();
}
