/* hil log export: a run.lcm as CSV, one row per tick, SI units (positions in
 * metres, voltages in volts, forces in newtons; encoder counts as counts). */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hil/hil.h"
#include "hil/runlog.h"

static void usage(FILE *f)
{
    fprintf(f, "usage: hil log export RUN.lcm [--channels cmd,drive,state,fb,ctrl,event]\n"
               "  writes CSV to stdout: tick,t_s, then the channels' fields prefixed with the\n"
               "  channel name; `event` adds one column with the tick's events\n"
               "  (source:text, separated by '; ').\n");
}

static void csv_text(FILE *f, const char *s)
{
    fputc('"', f);
    for (; *s; s++) {
        if (*s == '"')
            fputc('"', f);
        fputc(*s, f);
    }
    fputc('"', f);
}

/* Index of each tick's message in a channel's array (-1: none). */
static long *index_by_tick(const struct runlog *l, enum hil_msg_kind k, int64_t nticks)
{
    long *ix = malloc((size_t)nticks * sizeof *ix);
    if (!ix)
        return NULL;
    for (int64_t t = 0; t < nticks; t++)
        ix[t] = -1;
    size_t sz = hil_msg_types[k].size;
    for (size_t i = 0; i < l->n[k]; i++) {
        int64_t t = hil_msg_tick((const char *)l->data[k] + i * sz);
        if (t >= 0 && t < nticks)
            ix[t] = (long)i;
    }
    return ix;
}

static int export(const char *path, const char *channels)
{
    struct hil_err e;
    struct runlog l;
    if (runlog_load(&l, path, &e) < 0) {
        fprintf(stderr, "hil log export: %s\n", e.msg);
        return 1;
    }
    bool want[HIL_MSG_N] = {0};
    char list[256];
    snprintf(list, sizeof list, "%s", channels);
    for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
        const struct hil_msg_type *t = hil_msg_by_channel(tok);
        if (!t || t->kind == HIL_MSG_BENCH) {
            fprintf(stderr,
                    "hil log export: unknown channel '%s' (cmd, drive, state, fb, ctrl, "
                    "event)\n",
                    tok);
            runlog_free(&l);
            return 1;
        }
        want[t->kind] = true;
    }
    int64_t nticks = 0;
    for (int k = 0; k < HIL_MSG_N; k++) {
        if (k == HIL_MSG_BENCH)
            continue;
        size_t sz = hil_msg_types[k].size;
        for (size_t i = 0; i < l.n[k]; i++) {
            int64_t t = hil_msg_tick((const char *)l.data[k] + i * sz);
            if (t + 1 > nticks)
                nticks = t + 1;
        }
    }
    double frame_s = l.have_bench ? 1.0 / l.bench.frame_hz : 0;
    long *ix[HIL_MSG_N] = {0};
    for (int k = 0; k < HIL_MSG_N; k++)
        if (want[k] && k != HIL_MSG_EVENT)
            ix[k] = index_by_tick(&l, k, nticks);
    printf("tick,t_s");
    if (want[HIL_MSG_CMD])
        printf(",cmd.u_V,cmd.enable,cmd.flags");
    if (want[HIL_MSG_DRIVE])
        printf(",drive.u_V,drive.enable,drive.faults");
    if (want[HIL_MSG_STATE])
        printf(",state.x_table_m,state.x_motor_m,state.v_mps,state.a_mps2,state.f_drive_n,"
               "state.f_friction_n,state.defl_m,state.motor_counts,state.scale_counts,"
               "state.flags");
    if (want[HIL_MSG_FB])
        printf(",fb.motor_counts,fb.scale_counts,fb.flags");
    if (want[HIL_MSG_CTRL])
        printf(",ctrl.x_ref_m,ctrl.v_ref_mps,ctrl.a_ref_mps2,ctrl.pos_fb_m,ctrl.vel_fb_mps,"
               "ctrl.fe_m,ctrl.u_V,ctrl.enabled,ctrl.killed");
    if (want[HIL_MSG_EVENT])
        printf(",events");
    printf("\n");
    const hil_event_t *ev = runlog_events(&l);
    size_t nev = l.n[HIL_MSG_EVENT];
    for (int64_t t = 0; t < nticks; t++) {
        /* State of tick t is at the end of its frame; t_s is the frame's start. */
        printf("%lld,%.9g", (long long)t, t * frame_s);
        if (want[HIL_MSG_CMD]) {
            if (ix[HIL_MSG_CMD][t] >= 0) {
                const hil_cmd_t *m = &runlog_cmd(&l)[ix[HIL_MSG_CMD][t]];
                printf(",%.9g,%d,%d", m->u_v, m->enable, m->flags);
            } else
                printf(",,,");
        }
        if (want[HIL_MSG_DRIVE]) {
            if (ix[HIL_MSG_DRIVE][t] >= 0) {
                const hil_drive_t *m = &runlog_drive(&l)[ix[HIL_MSG_DRIVE][t]];
                printf(",%.9g,%d,%d", m->u_v, m->enable, m->faults);
            } else
                printf(",,,");
        }
        if (want[HIL_MSG_STATE]) {
            if (ix[HIL_MSG_STATE][t] >= 0) {
                const hil_state_t *m = &runlog_state(&l)[ix[HIL_MSG_STATE][t]];
                printf(",%.12g,%.12g,%.9g,%.9g,%.9g,%.9g,%.9g,%lld,%lld,%d", m->x_table_m,
                       m->x_motor_m, m->v_mps, m->a_mps2, m->f_drive_n, m->f_friction_n,
                       m->defl_m, (long long)m->motor_counts, (long long)m->scale_counts,
                       m->flags);
            } else
                printf(",,,,,,,,,,");
        }
        if (want[HIL_MSG_FB]) {
            if (ix[HIL_MSG_FB][t] >= 0) {
                const hil_fb_t *m = &runlog_fb(&l)[ix[HIL_MSG_FB][t]];
                printf(",%lld,%lld,%d", (long long)m->motor_counts, (long long)m->scale_counts,
                       m->flags);
            } else
                printf(",,,");
        }
        if (want[HIL_MSG_CTRL]) {
            if (ix[HIL_MSG_CTRL][t] >= 0) {
                const hil_ctrl_t *m = &runlog_ctrl(&l)[ix[HIL_MSG_CTRL][t]];
                printf(",%.12g,%.9g,%.9g,%.12g,%.9g,%.9g,%.9g,%d,%d", m->x_ref_m, m->v_ref_mps,
                       m->a_ref_mps2, m->pos_fb_m, m->vel_fb_mps, m->fe_m, m->u_v, m->enabled,
                       m->killed);
            } else
                printf(",,,,,,,,,");
        }
        if (want[HIL_MSG_EVENT]) {
            char buf[4096] = "";
            size_t off = 0;
            for (size_t i = 0; i < nev; i++) {
                if (ev[i].tick != t)
                    continue;
                int w = snprintf(buf + off, sizeof buf - off, "%s%s:%s", off ? "; " : "",
                                 (const char *)ev[i].source, (const char *)ev[i].text);
                if (w > 0 && (size_t)w < sizeof buf - off)
                    off += (size_t)w;
            }
            putchar(',');
            if (off)
                csv_text(stdout, buf);
        }
        putchar('\n');
    }
    for (int k = 0; k < HIL_MSG_N; k++)
        free(ix[k]);
    runlog_free(&l);
    return ferror(stdout) ? 1 : 0;
}

int hil_cmd_log(int argc, char **argv)
{
    if (argc < 2 || strcmp(argv[1], "export")) {
        if (argc >= 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))) {
            usage(stdout);
            return 0;
        }
        fprintf(stderr, "hil log: expected 'export'\n");
        usage(stderr);
        return 1;
    }
    static const struct option opts[] = {{"channels", required_argument, 0, 'c'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *channels = "cmd,drive,state,fb,ctrl,event";
    int c;
    optind = 1;
    argc--;
    argv++;
    while ((c = getopt_long(argc, argv, "c:h", opts, NULL)) != -1) {
        if (c == 'c')
            channels = optarg;
        else if (c == 'h') {
            usage(stdout);
            return 0;
        } else {
            usage(stderr);
            return 1;
        }
    }
    if (optind != argc - 1) {
        fprintf(stderr, "hil log export: expected one RUN.lcm\n");
        return 1;
    }
    return export(argv[optind], channels);
}
