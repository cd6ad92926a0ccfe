/* hil status: what a running bench is doing, from its shared memory, as JSON on stdout:
 * its clock (mode, released tick, end, frame rate) and every participant (health, pid,
 * last tick finished, restarts, realtime overruns and its latest finish), and per ring
 * what logd has lost. Read-only: it attaches the segments and holds nothing, so it may
 * be called at any rate beside a run (make soak samples it). Only the bench's user
 * can: the segments are its 0600 files. */
#include <errno.h>
#include <jansson.h>
#include <stdio.h>
#include <string.h>

#include "common/cliopt.h"
#include "hil/commands.h"
#include "node/topo.h"
#include "shm/clock.h"
#include "shm/ring.h"

static const char *health_name(enum shm_part_health h)
{
    static const char *const n[] = {"done", "working", "stalled", "dead", "not-joined"};
    return h >= 0 && h <= SHM_PART_NOT_JOINED ? n[h] : "?";
}

static void usage(FILE *f)
{
    fprintf(f, "usage: hil status [--instance NAME]\n\n"
               "A running bench's clock, participants and logd's ring losses as JSON.\n");
}

int hil_cmd_status(int argc, char **argv)
{
    const char *instance = "hil";
    const struct cliopt opts[] = {{"instance", 'i', CLIOPT_STR, &instance, NULL, NULL}, {0}};
    int first = cliopt_parse("hil status", argc, argv, opts, usage);
    if (first < 0)
        return first == CLIOPT_HELP ? 0 : 1;
    if (first != argc) {
        fprintf(stderr, "hil status: unexpected argument '%s'\n", argv[first]);
        return 1;
    }
    struct hb_err e = {0};
    char name[SHM_NAME_MAX];
    struct shm_clock clk;
    int rc = shm_name(name, sizeof name, instance, "clock", &e);
    if (rc == 0)
        rc = shm_clock_attach(&clk, name, &e);
    if (rc < 0) {
        fprintf(stderr, "hil status: %s\n", e.msg);
        return 1;
    }
    json_t *o = json_object();
    json_object_set_new(o, "instance", json_string(instance));
    json_object_set_new(o, "mode", json_string(clk.h->mode == SHM_CLOCK_REALTIME ? "realtime"
                                                                                 : "lockstep"));
    json_object_set_new(o, "frame_hz", json_integer(clk.h->frame_hz));
    json_object_set_new(o, "released", json_integer(shm_clock_released(&clk)));
    json_object_set_new(o, "end_tick", json_integer(shm_clock_end_tick(&clk)));
    struct shm_clock_part_status st[SHM_CLOCK_MAX_PARTS];
    int n = shm_clock_status(&clk, st, SHM_CLOCK_MAX_PARTS, 2000000000);
    json_t *parts = json_array();
    for (int i = 0; i < n && i < SHM_CLOCK_MAX_PARTS; i++) {
        json_t *p = json_object();
        json_object_set_new(p, "name", json_string(st[i].name));
        json_object_set_new(p, "health", json_string(health_name(st[i].health)));
        json_object_set_new(p, "pid", json_integer(st[i].pid));
        json_object_set_new(p, "done", json_integer(st[i].done));
        json_object_set_new(p, "restarts", json_integer(st[i].restarts));
        json_object_set_new(p, "overruns", json_integer((json_int_t)st[i].overruns));
        json_object_set_new(p, "worst_late_us", json_real(st[i].worst_late_ns / 1e3));
        json_array_append_new(parts, p);
    }
    json_object_set_new(o, "participants", parts);
    shm_clock_close(&clk);
    /* The bench's axes: its plant stages, plantd and plantd.NAME (node/topo.h). */
    char axes[TOPO_MAX_AXES][8] = {"x"};
    int naxes = 1;
    for (int i = 0; i < n && i < SHM_CLOCK_MAX_PARTS && naxes < TOPO_MAX_AXES; i++)
        if (!strncmp(st[i].name, "plantd.", 7) && strlen(st[i].name + 7) < sizeof axes[0])
            snprintf(axes[naxes++], sizeof axes[0], "%s", st[i].name + 7);
    struct topo topo;
    topo_init(&topo, naxes, axes);
    json_t *lost = json_object();
    for (int i = 0; i < topo.nr; i++) {
        if (!topo.r[i].t->logged || shm_name(name, sizeof name, instance, topo.r[i].name, &e) < 0)
            continue;
        struct shm_ring r;
        if (shm_ring_attach(&r, name, &(struct shm_ring_spec){0, 0}, &e) < 0)
            continue;
        json_object_set_new(lost, topo.r[i].name,
                            json_integer((json_int_t)shm_ring_consumer_lost(&r, "logd")));
        shm_ring_close(&r);
    }
    json_object_set_new(o, "logd_lost", lost);
    int bad = json_dumpf(o, stdout, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(9)) < 0 || printf("\n") < 0;
    json_decref(o);
    return bad ? 1 : 0;
}
