/* The network side of hil scope (scope/scope.h): libwebsockets for HTTP and the
 * WebSocket, LCM for the telemetry and the fault commands, one thread. LCM's socket is
 * adopted into libwebsockets' event loop as a raw descriptor, so a datagram is handled
 * as soon as it is readable, between page writes. */
#include "scope/scope.h"

#include <ctype.h>
#include <errno.h>
#include <lcm/lcm.h>
#include <libwebsockets.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "msg/faultlcm.h"
#include "hil_faultcmd_t.h"
#include "hil_figures_t.h"
#include "msg/msg.h"
#include "scope/live.h"
#include "scope/runs.h"
#include "shm/clock.h"

#define COOKIE "hilscope"
/* The pages load nothing from elsewhere and may not be framed by another site (whose
 * page could otherwise trick a click on a fault button). */
#define CSP "default-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:; " \
            "frame-ancestors 'none'"
#define RX_MAX 4096
#define ACKS 8
#define SCOPE_LCM_QUEUE 65536 /* messages a channel LCM may queue for us (its receive
                                 buffer below is the smaller limit) */

struct srv {
    const struct scope_opts *o;
    struct lws_context *ctx;
    struct lws_vhost *vh;
    const struct lws_protocols *ws_proto; /* the vhost's copy of protocols[PROTO_WS] */
    lcm_t *lcm;
    struct live live;
    char token[40]; /* random, for every scope: faults need it */
    bool loopback;
    char host[128];
    int port;                 /* the one listened on (--listen's 0: the kernel's pick) */
    struct scope_hosts hosts; /* on loopback: the Host headers that name us */
    char hosts_text[200];     /* the same, for the refusal */
    char ch_fault[96], ch_ack[104];
    int64_t fault_seq;
    /* Commands sent and waiting for faultd's answer (msg/faultlcm.h), which goes to
     * the page that sent them. */
    struct pending {
        struct lws *wsi;
        struct ws_pss *p;
        long id;
        int64_t seq, until_ns;
    } pend[32];
    int npend;
    struct auth auth; /* keyed with the run's key of the last command sent */
    uint8_t key[SHM_CLOCK_KEY_BYTES];
    bool have_auth;
    hil_faultack_t_subscription_t *ack_sub; /* freed before lcm_destroy (LCM does not) */
    struct jbuf msg; /* the message being written to a page */
    unsigned char *wbuf;
    size_t wcap;
    lws_sorted_usec_list_t tick;
    const volatile sig_atomic_t *stop;
    char lws_err[256]; /* the last error libwebsockets logged */
};

static struct srv *the_srv; /* for libwebsockets' log hook, which has no user pointer */

struct http_pss {
    struct jbuf body;
    size_t sent;
};

struct ws_pss {
    struct live_client c;
    bool control, hello_sent;
    int nack;
    char ack[ACKS][400];
    char rx[RX_MAX];
    size_t rxn;
    bool rx_overflow;
};

enum { PROTO_HTTP, PROTO_WS, PROTO_LCM };

/* ---- addresses and access ---- */

/* On loopback, only requests that name this server exactly: a site elsewhere that
 * rebinds its DNS name to 127.0.0.1 sends its own name in Host. Compared, not parsed
 * (scope/addr.h): libwebsockets' strict host check covers upgrades only and one name,
 * and its URI parser reads a port with atoi. */
static bool host_ok(const struct srv *s, struct lws *wsi)
{
    if (!s->loopback)
        return true;
    char h[256];
    if (lws_hdr_copy(wsi, h, sizeof h, WSI_TOKEN_HOST) <= 0)
        return false;
    return scope_hosts_match(&s->hosts, h);
}

/* A WebSocket from a browser carries the page's origin: it must be this server, over
 * its own scheme, under the name the request uses. */
static bool origin_ok(struct lws *wsi)
{
    char o[256], h[256];
    if (lws_hdr_copy(wsi, o, sizeof o, WSI_TOKEN_ORIGIN) <= 0)
        return true; /* not a browser: nothing can make it send on another site's behalf */
    if (lws_hdr_copy(wsi, h, sizeof h, WSI_TOKEN_HOST) <= 0)
        return false;
    return scope_origin_is(o, h);
}

static bool same(const char *a, const char *b)
{
    size_t na = strlen(a), nb = strlen(b);
    unsigned d = (unsigned)(na ^ nb);
    for (size_t i = 0; i < na && i < nb; i++)
        d |= (unsigned)(a[i] ^ b[i]);
    return d == 0;
}

static bool url_token(const struct srv *s, struct lws *wsi)
{
    char buf[128];
    const char *v = lws_get_urlarg_by_name(wsi, "token=", buf, sizeof buf);
    return v && same(v, s->token);
}

static bool token_ok(const struct srv *s, struct lws *wsi)
{
    if (!s->token[0])
        return true;
    if (url_token(s, wsi))
        return true;
    char c[1024];
    if (lws_hdr_copy(wsi, c, sizeof c, WSI_TOKEN_HTTP_COOKIE) <= 0)
        return false;
    for (char *t = strtok(c, ";"); t; t = strtok(NULL, ";")) {
        while (*t == ' ')
            t++;
        if (!strncmp(t, COOKIE "=", sizeof COOKIE) && same(t + sizeof COOKIE, s->token))
            return true;
    }
    return false;
}

/* Watching needs the token beyond loopback (unless open_view), and on loopback only
 * with require_token: there, what the page shows is the telemetry every local user can
 * read on LCM anyway. Faults need the token always (token_ok): another local user
 * reaches a loopback port as easily as the bench's. */
static bool view_ok(const struct srv *s, struct lws *wsi)
{
    return host_ok(s, wsi) && (s->o->open_view || (s->loopback && !s->o->require_token) ||
                               token_ok(s, wsi));
}

/* ---- HTTP ---- */

static int security_headers(struct lws *wsi, unsigned char **p, unsigned char *end)
{
    return lws_add_http_header_by_name(wsi, (const unsigned char *)"content-security-policy:",
                                       (const unsigned char *)CSP, (int)strlen(CSP), p, end) ||
           lws_add_http_header_by_name(wsi, (const unsigned char *)"x-frame-options:",
                                       (const unsigned char *)"DENY", 4, p, end);
}

static int send_headers(struct lws *wsi, int code, const char *type, size_t len,
                        bool set_cookie, const struct srv *s)
{
    unsigned char buf[LWS_PRE + 1024], *start = buf + LWS_PRE, *p = start,
                                       *end = buf + sizeof buf - 1;
    if (lws_add_http_common_headers(wsi, (unsigned)code, type, len, &p, end) ||
        lws_add_http_header_by_name(wsi, (const unsigned char *)"cache-control:",
                                    (const unsigned char *)"no-store", 8, &p, end) ||
        lws_add_http_header_by_name(wsi, (const unsigned char *)"x-content-type-options:",
                                    (const unsigned char *)"nosniff", 7, &p, end) ||
        security_headers(wsi, &p, end))
        return -1;
    if (set_cookie) {
        char ck[128];
        int n = snprintf(ck, sizeof ck, COOKIE "=%s; Path=/; HttpOnly; SameSite=Strict", s->token);
        if (lws_add_http_header_by_name(wsi, (const unsigned char *)"set-cookie:",
                                        (const unsigned char *)ck, n, &p, end))
            return -1;
    }
    return lws_finalize_write_http_header(wsi, start, &p, end) ? -1 : 0;
}

/* Answers with the body in p->body (written as the socket takes it). */
static int respond(struct lws *wsi, struct http_pss *p, int code, const char *type)
{
    if (!p->body.n)
        jbuf_printf(&p->body, "\n");
    if (send_headers(wsi, code, type, p->body.n, false, NULL) < 0)
        return -1;
    p->sent = 0;
    lws_callback_on_writable(wsi);
    return 0;
}

static int respond_text(struct lws *wsi, struct http_pss *p, int code, const char *msg)
{
    jbuf_reset(&p->body);
    jbuf_printf(&p->body, "%s\n", msg);
    return respond(wsi, p, code, "text/plain; charset=utf-8");
}

static int serve_file(struct srv *s, struct lws *wsi, struct http_pss *pss, const char *path,
                      bool set_cookie)
{
    const char *mime = runs_mime(path);
    if (!mime || access(path, R_OK) < 0)
        return respond_text(wsi, pss, 404, "not found");
    char hdr[768];
    unsigned char *p = (unsigned char *)hdr, *end = p + sizeof hdr;
    if (lws_add_http_header_by_name(wsi, (const unsigned char *)"cache-control:",
                                    (const unsigned char *)"no-cache", 8, &p, end) ||
        lws_add_http_header_by_name(wsi, (const unsigned char *)"x-content-type-options:",
                                    (const unsigned char *)"nosniff", 7, &p, end) ||
        security_headers(wsi, &p, end))
        return -1;
    if (set_cookie) {
        char ck[128];
        int n = snprintf(ck, sizeof ck, COOKIE "=%s; Path=/; HttpOnly; SameSite=Strict", s->token);
        if (lws_add_http_header_by_name(wsi, (const unsigned char *)"set-cookie:",
                                        (const unsigned char *)ck, n, &p, end))
            return -1;
    }
    int rc = lws_serve_http_file(wsi, path, mime, hdr, (int)(p - (unsigned char *)hdr));
    if (rc < 0 || (rc > 0 && lws_http_transaction_completed(wsi)))
        return -1;
    return 0;
}

/* A plain file name: letters, digits, '.', '-', '_', not starting with '.'. */
static bool plain_name(const char *n)
{
    if (!n[0] || n[0] == '.')
        return false;
    for (; *n; n++)
        if (!isalnum((unsigned char)*n) && *n != '.' && *n != '-' && *n != '_')
            return false;
    return true;
}

static void fingerprints(struct jbuf *b)
{
    jbuf_printf(b, "{\"cmd\":\"%016llx\",\"drive\":\"%016llx\",\"state\":\"%016llx\","
                   "\"fb\":\"%016llx\",\"ctrl\":\"%016llx\",\"event\":\"%016llx\","
                   "\"bench\":\"%016llx\"}",
                (unsigned long long)__hil_cmd_t_get_hash(), (unsigned long long)__hil_drive_t_get_hash(),
                (unsigned long long)__hil_state_t_get_hash(), (unsigned long long)__hil_fb_t_get_hash(),
                (unsigned long long)__hil_ctrl_t_get_hash(), (unsigned long long)__hil_event_t_get_hash(),
                (unsigned long long)__hil_bench_t_get_hash());
}

static int route(struct srv *s, struct lws *wsi, struct http_pss *p, const char *uri)
{
    jbuf_reset(&p->body);
    if (!view_ok(s, wsi)) {
        if (!host_ok(s, wsi))
            return respond_text(wsi, p, 403, s->hosts_text);
        return respond_text(wsi, p, 403, "hil scope: open the URL with ?token=... that hil "
                                          "scope printed when it started");
    }
    bool cookie = s->token[0] && url_token(s, wsi);
    char path[PATH_MAX + 256];
    if (!strcmp(uri, "/") || !strcmp(uri, "/index.html")) {
        snprintf(path, sizeof path, "%s/index.html", s->o->web_dir);
        return serve_file(s, wsi, p, path, cookie);
    }
    if (!strcmp(uri, "/runs") || !strcmp(uri, "/runs.html")) {
        snprintf(path, sizeof path, "%s/runs.html", s->o->web_dir);
        return serve_file(s, wsi, p, path, cookie);
    }
    if (!strncmp(uri, "/static/", 8) && plain_name(uri + 8)) {
        snprintf(path, sizeof path, "%s/%s", s->o->web_dir, uri + 8);
        return serve_file(s, wsi, p, path, false);
    }
    if (!strncmp(uri, "/uplot/", 7) && plain_name(uri + 7)) {
        snprintf(path, sizeof path, "%s/%s", s->o->uplot_dir, uri + 7);
        return serve_file(s, wsi, p, path, false);
    }
    if (!strcmp(uri, "/api/info")) {
        jbuf_printf(&p->body, "{\"instance\":");
        jbuf_str(&p->body, s->o->instance, 64);
        jbuf_printf(&p->body, ",\"control\":%s,\"token_required\":%s,\"runs_dir\":",
                    token_ok(s, wsi) ? "true" : "false",
                    s->token[0] ? "true" : "false");
        jbuf_str(&p->body, s->o->runs_dir, PATH_MAX);
        jbuf_printf(&p->body, ",\"telemetry_received\":%llu,\"fingerprints\":",
                    (unsigned long long)s->live.received);
        fingerprints(&p->body);
        jbuf_printf(&p->body, "}");
        return respond(wsi, p, 200, "application/json");
    }
    if (!strcmp(uri, "/api/runs")) {
        struct hb_err e;
        if (runs_list(s->o->runs_dir, &p->body, &e) < 0) {
            jbuf_reset(&p->body);
            jbuf_printf(&p->body, "{\"error\":");
            jbuf_str(&p->body, e.msg, sizeof e.msg);
            jbuf_printf(&p->body, "}");
            return respond(wsi, p, 404, "application/json");
        }
        return respond(wsi, p, 200, "application/json");
    }
    if (!strncmp(uri, "/files/", 7)) {
        int rc = runs_resolve(s->o->runs_dir, uri + 7, path, sizeof path);
        if (rc == -EINVAL)
            return respond_text(wsi, p, 403, "not a path under the runs folder");
        if (rc < 0)
            return respond_text(wsi, p, 404, "not found");
        return serve_file(s, wsi, p, path, false);
    }
    return respond_text(wsi, p, 404, "not found");
}

static int http_cb(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
                   size_t len)
{
    struct srv *s = lws_context_user(lws_get_context(wsi));
    struct http_pss *p = user;
    switch (reason) {
    case LWS_CALLBACK_HTTP:
        return route(s, wsi, p, in) < 0 ? -1 : 0;
    case LWS_CALLBACK_HTTP_WRITEABLE: {
        if (!p || !p->body.n)
            break;
        static unsigned char buf[LWS_PRE + 16384];
        size_t n = p->body.n - p->sent;
        if (n > sizeof buf - LWS_PRE)
            n = sizeof buf - LWS_PRE;
        memcpy(buf + LWS_PRE, p->body.p + p->sent, n);
        bool final = p->sent + n == p->body.n;
        if (lws_write(wsi, buf + LWS_PRE, n, final ? LWS_WRITE_HTTP_FINAL : LWS_WRITE_HTTP) != (int)n)
            return -1;
        p->sent += n;
        if (!final) {
            lws_callback_on_writable(wsi);
            return 0;
        }
        jbuf_reset(&p->body);
        return lws_http_transaction_completed(wsi) ? -1 : 0;
    }
    case LWS_CALLBACK_HTTP_DROP_PROTOCOL:
    case LWS_CALLBACK_CLOSED_HTTP:
        if (p)
            jbuf_free(&p->body);
        break;
    default:
        break;
    }
    return lws_callback_http_dummy(wsi, reason, user, in, len);
}

/* ---- the WebSocket ---- */

static int ws_send(struct srv *s, struct lws *wsi, const char *msg, size_t n)
{
    if (LWS_PRE + n > s->wcap) {
        size_t cap = LWS_PRE + n + 65536;
        unsigned char *b = realloc(s->wbuf, cap);
        if (!b)
            return -1;
        s->wbuf = b;
        s->wcap = cap;
    }
    memcpy(s->wbuf + LWS_PRE, msg, n);
    return lws_write(wsi, s->wbuf + LWS_PRE, n, LWS_WRITE_TEXT) < (int)n ? -1 : 0;
}

static void ack(struct ws_pss *p, long id, bool ok, int64_t seq, const char *err,
                const char *text)
{
    if (p->nack == ACKS)
        return; /* a page that floods without reading loses its answers, not the server */
    struct jbuf b = {0};
    jbuf_printf(&b, "{\"t\":\"ack\",\"id\":%ld,\"ok\":%s,\"seq\":%lld", id, ok ? "true" : "false",
                (long long)seq);
    if (err) {
        jbuf_printf(&b, ",\"error\":");
        jbuf_str(&b, err, 300);
    }
    if (text) {
        jbuf_printf(&b, ",\"text\":");
        jbuf_str(&b, text, 200);
    }
    jbuf_printf(&b, "}");
    if (!b.oom)
        snprintf(p->ack[p->nack++], sizeof p->ack[0], "%s", b.p);
    jbuf_free(&b);
}

/* How long faultd has to answer a command (it answers on receipt, not at a tick). */
#define ANSWER_NS 2000000000LL

/* The key of the bench's run, from its clock, which only the bench's user can open:
 * the key changes with every run, so it is read for every command. Returns 0, or -1
 * with the reason. */
static int sign_key(struct srv *s, char *why, size_t len)
{
    struct hb_err e = {0};
    char name[SHM_NAME_MAX];
    struct shm_clock c;
    int rc = shm_name(name, sizeof name, s->o->instance, "clock", &e);
    if (rc == 0)
        rc = shm_clock_attach(&c, name, &e);
    if (rc < 0) {
        snprintf(why, len, "cannot sign the command with the run's key: %.200s", e.msg);
        return -1;
    }
    uint8_t key[SHM_CLOCK_KEY_BYTES];
    shm_clock_key(&c, key);
    shm_clock_close(&c);
    if (s->have_auth && !memcmp(key, s->key, sizeof key))
        return 0;
    if (s->have_auth)
        auth_free(&s->auth);
    s->have_auth = auth_init(&s->auth, key) == 0;
    memcpy(s->key, key, sizeof key);
    if (!s->have_auth) {
        snprintf(why, len, "libcrypto has no HMAC-SHA256: commands cannot be signed");
        return -1;
    }
    return 0;
}

static void drop_pending(struct srv *s, int i)
{
    s->pend[i] = s->pend[--s->npend];
}

/* faultd's answer to one of ours: to the page that sent the command. */
static void on_ack(const lcm_recv_buf_t *rb, const char *ch, const hil_faultack_t *m, void *user)
{
    (void)rb;
    (void)ch;
    struct srv *s = user;
    if (!s->have_auth || !faultlcm_verify_ack(&s->auth, m))
        return; /* not faultd's, or of another run */
    for (int i = 0; i < s->npend; i++)
        if (s->pend[i].seq == m->seq) {
            struct pending q = s->pend[i];
            drop_pending(s, i);
            bool refused = m->status == FAULTACK_REFUSED;
            ack(q.p, q.id, !refused, m->seq, refused ? m->text : NULL,
                refused ? NULL : m->text);
            lws_callback_on_writable(q.wsi);
            return;
        }
}

static void expire_pending(struct srv *s)
{
    int64_t now = hb_now_ns();
    for (int i = 0; i < s->npend;)
        if (now >= s->pend[i].until_ns) {
            struct pending q = s->pend[i];
            drop_pending(s, i);
            ack(q.p, q.id, false, q.seq,
                "no answer from faultd within 2 s (is the bench running? its faultd.log says "
                "why)",
                NULL);
            lws_callback_on_writable(q.wsi);
        } else {
            i++;
        }
}

static void forget_page(struct srv *s, struct ws_pss *p)
{
    for (int i = 0; i < s->npend;)
        if (s->pend[i].p == p)
            drop_pending(s, i);
        else
            i++;
}

static void on_page_message(struct srv *s, struct lws *wsi, struct ws_pss *p)
{
    struct jflat o;
    if (jflat_parse(&o, p->rx, p->rxn) < 0) {
        ack(p, -1, false, 0, "not a flat JSON object", NULL);
        return;
    }
    const char *t = jflat_str(&o, "t");
    if (!t || strcmp(t, "fault")) {
        ack(p, -1, false, 0, "unknown message (expected \"t\":\"fault\")", NULL);
        return;
    }
    struct faultcmd c;
    long id;
    char err[300];
    if (live_parse_fault(&o, s->live.have_fig ? (uint32_t)s->live.fig.frame_hz : 0, &c, &id, err,
                         sizeof err) < 0) {
        ack(p, id, false, 0, err, NULL);
        return;
    }
    if (!p->control) {
        ack(p, id, false, 0,
            "this page may only watch: open the URL with ?token=... that hil scope printed", NULL);
        return;
    }
    if (s->npend == (int)(sizeof s->pend / sizeof s->pend[0])) {
        ack(p, id, false, 0, "too many commands waiting for faultd's answer", NULL);
        return;
    }
    char why[300];
    if (sign_key(s, why, sizeof why) < 0) {
        ack(p, id, false, 0, why, NULL);
        return;
    }
    s->fault_seq = faultlcm_next_seq(s->fault_seq);
    hil_faultcmd_t m = {.seq = s->fault_seq,
                        .kind = (int8_t)c.kind,
                        .on = c.on,
                        .channel = (int8_t)c.channel,
                        .value = c.value};
    faultlcm_sign_cmd(&s->auth, &m);
    if (hil_faultcmd_t_publish(s->lcm, s->ch_fault, &m) < 0) {
        ack(p, id, false, m.seq, "publishing on LCM failed", NULL);
        return;
    }
    s->pend[s->npend++] = (struct pending){wsi, p, id, m.seq, hb_now_ns() + ANSWER_NS};
}

static int ws_cb(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
                 size_t len)
{
    struct srv *s = lws_context_user(lws_get_context(wsi));
    struct ws_pss *p = user;
    switch (reason) {
    case LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION:
        if (!view_ok(s, wsi) || !origin_ok(wsi))
            return 1; /* refused before the handshake completes */
        if (p)
            p->control = token_ok(s, wsi); /* true when there is no token */
        break;
    case LWS_CALLBACK_ESTABLISHED:
        lws_callback_on_writable(wsi);
        break;
    case LWS_CALLBACK_CLOSED:
        forget_page(s, p); /* its answers have nowhere to go */
        break;
    case LWS_CALLBACK_RECEIVE:
        if (p->rxn + len > sizeof p->rx - 1)
            p->rx_overflow = true;
        else {
            memcpy(p->rx + p->rxn, in, len);
            p->rxn += len;
        }
        if (lws_is_final_fragment(wsi)) {
            if (p->rx_overflow)
                ack(p, -1, false, 0, "message too long", NULL);
            else
                on_page_message(s, wsi, p);
            p->rxn = 0;
            p->rx_overflow = false;
            lws_callback_on_writable(wsi);
        }
        break;
    case LWS_CALLBACK_SERVER_WRITEABLE: {
        if (!p->hello_sent) {
            struct jbuf b = {0};
            jbuf_printf(&b, "{\"t\":\"hello\",\"version\":1,\"instance\":");
            jbuf_str(&b, s->o->instance, 64);
            jbuf_printf(&b, ",\"control\":%s,\"token_required\":%s}", p->control ? "true" : "false",
                        s->token[0] ? "true" : "false");
            int rc = b.oom ? -1 : ws_send(s, wsi, b.p, b.n);
            jbuf_free(&b);
            if (rc < 0)
                return -1;
            p->hello_sent = true;
        } else if (p->nack) {
            if (ws_send(s, wsi, p->ack[0], strlen(p->ack[0])) < 0)
                return -1;
            memmove(p->ack[0], p->ack[1], (size_t)(p->nack - 1) * sizeof p->ack[0]);
            p->nack--;
        } else {
            int rc = live_client_next(&s->live, &p->c, &s->msg);
            if (rc < 0)
                return -1;
            if (rc == 1 && ws_send(s, wsi, s->msg.p, s->msg.n) < 0)
                return -1;
        }
        if (p->nack || live_client_pending(&s->live, &p->c))
            lws_callback_on_writable(wsi);
        break;
    }
    default:
        break;
    }
    return 0;
}

/* ---- LCM ---- */

static void notify(struct srv *s)
{
    if (s->ws_proto)
        lws_callback_on_writable_all_protocol_vhost(s->vh, s->ws_proto);
}

static void on_lcm(const lcm_recv_buf_t *rb, const char *channel, void *user)
{
    struct srv *s = user;
    if (live_lcm(&s->live, channel, rb->data, rb->data_size) == 1)
        notify(s);
}

static int lcm_cb(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
                  size_t len)
{
    (void)user;
    (void)in;
    (void)len;
    struct srv *s = lws_context_user(lws_get_context(wsi));
    if (reason == LWS_CALLBACK_RAW_RX_FILE) {
        /* Everything LCM has queued, but not forever: pages get their turn. */
        for (int i = 0; i < 512 && lcm_handle_timeout(s->lcm, 0) > 0; i++)
            ;
    }
    return 0;
}

static const struct lws_protocols protocols[] = {
    {"http", http_cb, sizeof(struct http_pss), 0, 0, NULL, 0},
    {"hil-scope", ws_cb, sizeof(struct ws_pss), RX_MAX, 0, NULL, 0},
    {"lcm", lcm_cb, 0, 0, 0, NULL, 0},
    {NULL, NULL, 0, 0, 0, NULL, 0}};

static void on_lws_log(int level, const char *line)
{
    if (the_srv && (level & LLL_ERR))
        snprintf(the_srv->lws_err, sizeof the_srv->lws_err, "%s", line);
}

/* Wakes the loop now and then, so that a stop request is seen within 200 ms. */
static void on_tick(lws_sorted_usec_list_t *sul)
{
    struct srv *s = lws_container_of(sul, struct srv, tick);
    if (*s->stop)
        lws_cancel_service(s->ctx);
    expire_pending(s);
    lws_sul_schedule(s->ctx, 0, &s->tick, on_tick, 200 * LWS_US_PER_MS);
}

int scope_run(const struct scope_opts *o, const volatile sig_atomic_t *stop, scope_ready_fn ready,
              void *arg, struct hb_err *e)
{
    static struct srv S;
    struct srv *s = &S;
    memset(s, 0, sizeof *s);
    s->o = o;
    s->stop = stop;
    the_srv = s;
    live_init(&s->live, o->instance);
    faultlcm_channel(s->ch_fault, sizeof s->ch_fault, o->instance);
    faultlcm_ack_channel(s->ch_ack, sizeof s->ch_ack, o->instance);
    int rc = 0;
    if (scope_parse_listen(o->listen, s->host, sizeof s->host, &s->port) < 0)
        return hb_err_set(e, -EINVAL,
                           "--listen %s: expected PORT, HOST:PORT or [IPV6]:PORT, e.g. "
                           "127.0.0.1:8080",
                           o->listen);
    s->loopback = s->host[0] && scope_is_loopback(s->host);
    char probe[PATH_MAX + 32];
    snprintf(probe, sizeof probe, "%s/index.html", o->web_dir);
    if (access(probe, R_OK) < 0)
        return hb_err_set(e, -ENOENT, "the page is missing: %s (run make)", probe);
    snprintf(probe, sizeof probe, "%s/uPlot.iife.min.js", o->uplot_dir);
    if (access(probe, R_OK) < 0)
        return hb_err_set(e, -ENOENT,
                           "uPlot is missing: %s (make installs it from npm; see the build's "
                           "message)",
                           probe);
    {
        unsigned char r[16];
        if (getrandom(r, sizeof r, 0) != (ssize_t)sizeof r)
            return hb_err_set(e, -EIO, "no random numbers for the token: %s", strerror(errno));
        for (int i = 0; i < 16; i++)
            sprintf(s->token + 2 * i, "%02x", r[i]);
    }
    s->lcm = lcm_create(o->lcm_url);
    if (!s->lcm)
        return hb_err_set(e, -EIO, "LCM URL %s did not open", o->lcm_url ? o->lcm_url : "(default)");
    /* The first axis's channels, and a further axis's (NAME.state, NAME.ctrl: LCM's
     * channel names are regular expressions). */
    static const char *const what[] = {"state", "ctrl", "event", "figures", "[xyz]\\.state",
                                       "[xyz]\\.ctrl"};
    for (int i = 0; i < 6; i++) {
        char ch[128];
        snprintf(ch, sizeof ch, "hil\\.%s\\.%s", o->instance, what[i]);
        lcm_subscription_t *sub = lcm_subscribe(s->lcm, ch, on_lcm, s);
        /* LCM keeps 30 undispatched messages a channel and drops the rest. A lockstep
         * bench sends some hundreds a second, and a page loading the history can keep
         * this loop busy longer than 30 of them last: the page then lost samples. */
        if (!sub || lcm_subscription_set_queue_capacity(sub, SCOPE_LCM_QUEUE) < 0) {
            rc = hb_err_set(e, -EIO, "cannot subscribe to %s", ch);
            goto out_lcm;
        }
    }
    if (!(s->ack_sub = hil_faultack_t_subscribe(s->lcm, s->ch_ack, on_ack, s))) {
        rc = hb_err_set(e, -EIO, "cannot subscribe to %s", s->ch_ack);
        goto out_lcm;
    }
    lws_set_log_level(LLL_ERR | LLL_WARN, on_lws_log);
    struct lws_context_creation_info info;
    memset(&info, 0, sizeof info);
    info.port = s->port;
    info.iface = s->host[0] ? s->host : NULL;
    info.protocols = protocols;
    info.user = s;
    info.options = LWS_SERVER_OPTION_VALIDATE_UTF8;
    if (s->host[0] && !strchr(s->host, ':'))
        info.options |= LWS_SERVER_OPTION_DISABLE_IPV6;
    s->ctx = lws_create_context(&info);
    if (!s->ctx) {
        rc = hb_err_set(e, -EADDRNOTAVAIL, "cannot listen on %s: %s", o->listen,
                         s->lws_err[0] ? s->lws_err : "libwebsockets refused it");
        goto out_lcm;
    }
    struct lws_vhost *vh = s->vh = lws_get_vhost_by_name(s->ctx, "default");
    s->ws_proto = vh ? lws_vhost_name_to_protocol(vh, protocols[PROTO_WS].name) : NULL;
    int port = vh ? lws_get_vhost_listen_port(vh) : s->port;
    if (port <= 0) {
        rc = hb_err_set(e, -EADDRNOTAVAIL, "cannot listen on %s: %s", o->listen,
                         s->lws_err[0] ? s->lws_err : "no listening socket");
        goto out_ctx;
    }
    s->port = port;
    if (s->loopback) {
        if (scope_hosts_for(&s->hosts, s->host, port) < 0) {
            rc = hb_err_set(e, -EINVAL, "--listen %s: not a loopback address", o->listen);
            goto out_ctx;
        }
        int n = snprintf(s->hosts_text, sizeof s->hosts_text,
                         "hil scope: this server answers to Host");
        for (int i = 0; i < s->hosts.n && n < (int)sizeof s->hosts_text; i++)
            n += snprintf(s->hosts_text + n, sizeof s->hosts_text - (size_t)n, "%s %s",
                          i ? (i == s->hosts.n - 1 ? " or" : ",") : "", s->hosts.host[i]);
    }
    lws_sock_file_fd_type fd;
    fd.filefd = dup(lcm_get_fileno(s->lcm)); /* libwebsockets closes its own copy */
    if (fd.filefd < 0 || !lws_adopt_descriptor_vhost(vh, LWS_ADOPT_RAW_FILE_DESC, fd, "lcm", NULL)) {
        rc = hb_err_set(e, -EIO, "cannot watch LCM's socket");
        goto out_ctx;
    }
    lws_sul_schedule(s->ctx, 0, &s->tick, on_tick, 200 * LWS_US_PER_MS);
    char url[512];
    const char *h = s->host[0] ? s->host : "0.0.0.0";
    bool v6 = strchr(h, ':') != NULL;
    int n = snprintf(url, sizeof url, "http://%s%s%s:%d/", v6 ? "[" : "", h, v6 ? "]" : "", port);
    if (s->token[0])
        snprintf(url + n, sizeof url - (size_t)n, "?token=%s", s->token);
    if (ready)
        ready(arg, url, s->token);
    while (!*stop)
        if (lws_service(s->ctx, 0) < 0)
            break;
out_ctx:
    lws_context_destroy(s->ctx);
out_lcm:
    if (s->ack_sub)
        hil_faultack_t_unsubscribe(s->lcm, s->ack_sub);
    lcm_destroy(s->lcm);
    if (s->have_auth)
        auth_free(&s->auth);
    jbuf_free(&s->msg);
    free(s->wbuf);
    the_srv = NULL;
    return rc;
}
