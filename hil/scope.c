/* hil scope: the live scope in a browser (scope/scope.h). This file is its command
 * line: options, where the pages are, signals, what is printed. */
#include <libgen.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/cliopt.h"
#include "hil/commands.h"
#include "scope/addr.h"
#include "scope/scope.h"

static volatile sig_atomic_t scope_stop;

static void on_signal(int sig)
{
    (void)sig;
    scope_stop = 1;
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: hil scope [--listen 127.0.0.1:8080] [--instance NAME] [--lcm URL] [--runs DIR]\n"
            "                 [--open-view] [--web DIR]\n\n"
            "Serves a live scope of a running bench in the browser: traces of reference,\n"
            "positions, following and table error, command voltage and drive force, the\n"
            "events as marks, the run's figures so far, buttons for manual faults; and a\n"
            "page of the run directories under DIR, any of them overlaid on the same axes.\n"
            "It reads the bench's LCM telemetry (logd), never its shared memory.\n\n"
            "  --listen ADDR   PORT, HOST:PORT or [IPV6]:PORT (default 127.0.0.1:8080; PORT 0:\n"
            "                  any free port). A token printed at start (in the URL) is\n"
            "                  needed for faults, also on loopback, where other local users\n"
            "                  reach the port too; beyond loopback for viewing too unless\n"
            "                  --open-view\n"
            "  --instance NAME the bench to watch (default hil)\n"
            "  --lcm URL       LCM URL of the telemetry (default $LCM_DEFAULT_URL or LCM's own)\n"
            "  --runs DIR      the folder of run directories for the runs page (default runs)\n"
            "  --open-view     bound beyond loopback: let anyone who reaches it watch (faults\n"
            "                  still need the token)\n"
            "  --token         need the token on loopback to watch too\n"
            "  --web DIR       the pages (default: the build's bin/../web, or an installed\n"
            "                  bin/../share/hilbench/web)\n"
            "  --ready-fd N    write the URL as one line to file descriptor N once listening\n\n"
            "examples: hil scope                       then open http://127.0.0.1:8080/\n"
            "          hil run scenarios/default.ini --scope\n"
            "          hil scope --listen 0.0.0.0:8080 --open-view    (a lab screen)\n");
}

struct ready_ctx {
    int fd;
    const struct scope_opts *o;
};

static void on_ready(void *arg, const char *url, const char *token)
{
    struct ready_ctx *r = arg;
    printf("hil scope: watching bench '%s'; live page %s\n", r->o->instance, url);
    printf("hil scope: runs of %s: %.*sruns%s\n", r->o->runs_dir,
           (int)(strchr(url + 7, '/') - url + 1), url, strchr(url, '?') ? strchr(url, '?') : "");
    char host[128];
    int port;
    bool loopback = scope_parse_listen(r->o->listen, host, sizeof host, &port) == 0 &&
                    host[0] && scope_is_loopback(host);
    if (token[0])
        printf("hil scope: token %s: needed to inject faults%s\n", token,
               r->o->open_view || (loopback && !r->o->require_token) ? "" : " and to watch");
    fflush(stdout);
    if (r->fd >= 0) {
        dprintf(r->fd, "%s\n", url);
        close(r->fd);
        r->fd = -1;
    }
}

int hil_cmd_scope(int argc, char **argv)
{
    struct scope_opts o = {.listen = "127.0.0.1:8080", .instance = "hil", .runs_dir = "runs"};
    const char *web = NULL;
    int ready_fd = -1;
    const struct cliopt opts[] = {{"listen", 'l', CLIOPT_STR, &o.listen, NULL, NULL},
                                  {"instance", 'i', CLIOPT_STR, &o.instance, NULL, NULL},
                                  {"lcm", 'L', CLIOPT_STR, &o.lcm_url, NULL, NULL},
                                  {"runs", 'r', CLIOPT_STR, &o.runs_dir, NULL, NULL},
                                  {"web", 'w', CLIOPT_STR, &web, NULL, NULL},
                                  {"open-view", 'o', CLIOPT_FLAG, &o.open_view, NULL, NULL},
                                  {"token", 't', CLIOPT_FLAG, &o.require_token, NULL, NULL},
                                  {"ready-fd", 'f', CLIOPT_CALL, NULL, cliopt_int, &ready_fd},
                                  {0}};
    int first = cliopt_parse("hil scope", argc, argv, opts, usage);
    if (first < 0)
        return first == CLIOPT_HELP ? 0 : 1;
    if (first != argc) {
        fprintf(stderr, "hil scope: unexpected argument '%s'\n", argv[first]);
        usage(stderr);
        return 1;
    }
    /* The build puts the pages and uPlot in build/web, beside build/bin/hil. */
    char webdir[PATH_MAX], uplot[PATH_MAX + 16];
    if (web) {
        snprintf(webdir, sizeof webdir, "%s", web);
    } else {
        char self[PATH_MAX];
        ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
        if (n < 0) {
            fprintf(stderr, "hil scope: cannot find my own executable\n");
            return 1;
        }
        self[n] = 0;
        const char *bin = dirname(self);
        snprintf(webdir, sizeof webdir, "%s/../web", bin);
        char probe[PATH_MAX + 16];
        snprintf(probe, sizeof probe, "%s/index.html", webdir);
        if (access(probe, R_OK) < 0) /* installed: make install */
            snprintf(webdir, sizeof webdir, "%s/../share/hilbench/web", bin);
    }
    snprintf(uplot, sizeof uplot, "%s/uplot", webdir);
    o.web_dir = webdir;
    o.uplot_dir = uplot;
    struct sigaction sa = {0};
    sa.sa_handler = on_signal; /* no SA_RESTART: the event loop's poll returns */
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    struct ready_ctx rc = {ready_fd, &o};
    struct hb_err e = {0};
    if (scope_run(&o, &scope_stop, on_ready, &rc, &e) < 0) {
        fprintf(stderr, "hil scope: %s\n", e.msg);
        if (rc.fd >= 0)
            close(rc.fd);
        return 1;
    }
    return 0;
}
