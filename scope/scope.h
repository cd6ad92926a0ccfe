/* scope: the live scope's server (`hil scope`): a web page, the bench's telemetry on a
 * WebSocket, manual faults back to faultd, and the run directories under a folder.
 *
 * It reads LCM telemetry only (logd's hil.<instance>.state, .ctrl, .event, .figures, and
 * a second axis's .NAME.state and .NAME.ctrl), never the bench's shared memory, so it
 * can watch a bench on another host of the network and cannot hold the loop back. Manual faults go out on hil.<instance>.fault
 * (faultd/faultcmd.h). HTTP and WebSocket are libwebsockets, one thread: LCM's socket
 * is polled by the same event loop (scope/server.c); what is kept and said to each page
 * is scope/live.h, the run directories scope/runs.h.
 *
 *   GET /                 the live page (web/index.html)
 *   GET /runs             the runs page (web/runs.html)
 *   GET /static/NAME      the pages' scripts and styles (web/)
 *   GET /uplot/NAME       uPlot (installed from npm by the build)
 *   GET /api/info         what this scope is: instance, whether this page may inject
 *                         faults, the LCM fingerprints of the log's message types
 *   GET /api/runs         the run directories (scope/runs.h)
 *   GET /files/REL        a file of a run directory
 *   WS  /ws (protocol hil-scope)  telemetry out, fault commands in (scope/live.h)
 *
 * Safety: it listens on loopback unless told otherwise, and then answers only a Host
 * header that is exactly one of its names with its port (scope/addr.h: a web page
 * elsewhere cannot reach it through DNS rebinding), and a WebSocket only from the
 * Origin http:// and that host (another site's page in the same browser cannot send
 * faults). It makes a random token, which it hands to ready(): faults need it always
 * (on loopback too: another local user reaches a loopback port as easily as the
 * bench's user, and the scope signs what it sends with the run's key); viewing needs
 * it beyond loopback unless open_view, on loopback only with require_token. A page
 * shows it once as ?token=...; the server then keeps it in a cookie for that origin. Every answer forbids
 * framing by another site (a framed page could be made to take a click on a fault
 * button) and loading anything from elsewhere (Content-Security-Policy).
 *
 *     struct scope_opts o = {.listen = "127.0.0.1:8080", .instance = "hil", .runs_dir = "runs",
 *                            .web_dir = "build/web", .uplot_dir = "build/web/uplot"};
 *     if (scope_run(&o, &stop, on_ready, NULL, &e) < 0) fprintf(stderr, "%s\n", e.msg);
 */
#ifndef HIL_SCOPE_SCOPE_H
#define HIL_SCOPE_SCOPE_H

#include <signal.h>
#include <stdbool.h>

#include "common/err.h"
#include "scope/addr.h"

struct scope_opts {
    const char *listen;    /* [HOST:]PORT or [V6]:PORT; HOST empty or 0.0.0.0: every address;
                              PORT 0: any free port */
    const char *instance;  /* the bench to watch */
    const char *lcm_url;   /* NULL: $LCM_DEFAULT_URL or LCM's default */
    const char *runs_dir;  /* the folder of run directories */
    const char *web_dir;   /* the pages (index.html, runs.html, *.js, *.css) */
    const char *uplot_dir; /* uPlot's dist/ folder */
    bool open_view;        /* bound beyond loopback: viewing without the token */
    bool require_token;    /* a token also on loopback (a machine shared with others) */
};

/* Called once the server listens: url (with ?token= when there is one) and the token
 * ("" on loopback). */
typedef void (*scope_ready_fn)(void *arg, const char *url, const char *token);

/* Serves until *stop is set. Returns 0, or negative errno with a message (the address
 * cannot be bound, LCM does not open, a folder is missing). */
int scope_run(const struct scope_opts *o, const volatile sig_atomic_t *stop, scope_ready_fn ready,
              void *arg, struct hb_err *e);

#endif
