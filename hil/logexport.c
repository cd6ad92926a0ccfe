/* hil log export: a run.lcm as CSV, one row per tick, SI units (positions in
 * metres, voltages in volts, forces in newtons; encoder counts as counts). */
#include <errno.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/cliopt.h"
#include "hil/commands.h"
#include "hil/logexport.h"
#include "runlog/runlog.h"

static void usage(FILE *f)
{
    fprintf(
        f,
        "usage: hil log export RUN.lcm [--channels cmd,drive,state,fb,ctrl,event] [--axis NAME]\n"
        "                              [--partial]\n"
        "  writes CSV to stdout: tick,t_s, then the channels' fields prefixed with the\n"
        "  channel name; `event` adds one column with the tick's events\n"
        "  (source:text, separated by '; ').\n"
        "  A log that is corrupt or ends before the run's end_tick is an error naming\n"
        "  where it ends; --partial exports the whole events before that point.\n"
        "  --axis NAME: the data channels of that axis of a bench of several (default:\n"
        "  x, the first; the events are the bench's).\n");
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

/* Events sorted by tick (stable: a tick's events keep their log order), as indices. */
static int cmp_event(const void *a, const void *b, void *arg)
{
    const hil_event_t *ev = arg;
    size_t i = *(const size_t *)a, j = *(const size_t *)b;
    if (ev[i].tick != ev[j].tick)
        return ev[i].tick < ev[j].tick ? -1 : 1;
    return i < j ? -1 : i > j;
}

int logexport_csv(const struct runlog *l, const char *channels, FILE *out, struct hb_err *e)
{
    int ret = 0;
    size_t *evorder = NULL;
    bool want[HIL_MSG_N] = {0};
    char list[256];
    snprintf(list, sizeof list, "%s", channels);
    for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
        const struct hil_msg_type *t = hil_msg_by_channel(tok);
        if (!t || t->kind == HIL_MSG_BENCH) {
            ret = hb_err_set(e, -EINVAL,
                              "unknown channel '%s' (cmd, drive, state, fb, ctrl, event)", tok);
            goto out;
        }
        want[t->kind] = true;
    }
    /* runlog checked every tick against end_tick and each data channel's ticks to
     * increase, so one cursor per channel walks the rows, and a row is a tick that some
     * message has: the row count is bounded by the log's size, not by a tick it names
     * (an event at tick 9e8 of a partial log made 9e8 rows; found by
     * tests/fuzz/fuzz_runlog.c). Events may come out of tick order (realtime): sorted
     * once. */
    const hil_event_t *ev = runlog_events(l);
    size_t nev = l->n[HIL_MSG_EVENT];
    evorder = malloc((nev ? nev : 1) * sizeof *evorder);
    if (!evorder) {
        ret = hb_err_set(e, -ENOMEM, "out of memory");
        goto out;
    }
    for (size_t i = 0; i < nev; i++)
        evorder[i] = i;
    qsort_r(evorder, nev, sizeof *evorder, cmp_event, (void *)ev);
    double frame_s = 1.0 / l->bench.frame_hz;
    fprintf(out, "tick,t_s");
    if (want[HIL_MSG_CMD])
        fprintf(out, ",cmd.u_V,cmd.enable,cmd.flags");
    if (want[HIL_MSG_DRIVE])
        fprintf(out, ",drive.u_V,drive.enable,drive.faults");
    if (want[HIL_MSG_STATE])
        fprintf(out,
                ",state.x_table_m,state.x_motor_m,state.v_mps,state.a_mps2,state.f_drive_n,"
                "state.f_friction_n,state.defl_m,state.motor_counts,state.scale_counts,"
                "state.flags");
    if (want[HIL_MSG_FB])
        fprintf(out, ",fb.motor_counts,fb.scale_counts,fb.flags");
    if (want[HIL_MSG_CTRL])
        fprintf(out,
                ",ctrl.x_ref_m,ctrl.v_ref_mps,ctrl.a_ref_mps2,ctrl.pos_fb_m,ctrl.vel_fb_mps,"
                "ctrl.fe_m,ctrl.u_V,ctrl.enabled,ctrl.killed");
    if (want[HIL_MSG_EVENT])
        fprintf(out, ",events");
    fprintf(out, "\n");
    size_t cur[HIL_MSG_N] = {0}, ie = 0;
#define AT(k, T)                                                                               \
    (cur[k] < l->n[k] && ((const T *)l->data[k])[cur[k]].tick == t                             \
         ? &((const T *)l->data[k])[cur[k]++]                                                  \
         : NULL)
    for (;;) {
        int64_t t = INT64_MAX;
        for (int k = 0; k < HIL_MSG_N; k++) {
            if (k == HIL_MSG_BENCH || k == HIL_MSG_EVENT || cur[k] >= l->n[k])
                continue;
            int64_t tk =
                hil_msg_tick((const char *)l->data[k] + cur[k] * hil_msg_types[k].size);
            if (tk < t)
                t = tk;
        }
        if (ie < nev && ev[evorder[ie]].tick < t)
            t = ev[evorder[ie]].tick;
        if (t == INT64_MAX)
            break;
        /* State of tick t is at the end of its frame; t_s is the frame's start. */
        fprintf(out, "%lld,%.9g", (long long)t, t * frame_s);
        const hil_cmd_t *mc = AT(HIL_MSG_CMD, hil_cmd_t);
        const hil_drive_t *md = AT(HIL_MSG_DRIVE, hil_drive_t);
        const hil_state_t *ms = AT(HIL_MSG_STATE, hil_state_t);
        const hil_fb_t *mf = AT(HIL_MSG_FB, hil_fb_t);
        const hil_ctrl_t *mt = AT(HIL_MSG_CTRL, hil_ctrl_t);
        if (want[HIL_MSG_CMD]) {
            if (mc)
                fprintf(out, ",%.9g,%d,%d", mc->u_v, mc->enable, mc->flags);
            else
                fprintf(out, ",,,");
        }
        if (want[HIL_MSG_DRIVE]) {
            if (md)
                fprintf(out, ",%.9g,%d,%d", md->u_v, md->enable, md->faults);
            else
                fprintf(out, ",,,");
        }
        if (want[HIL_MSG_STATE]) {
            if (ms)
                fprintf(out, ",%.12g,%.12g,%.9g,%.9g,%.9g,%.9g,%.9g,%lld,%lld,%d",
                        ms->x_table_m, ms->x_motor_m, ms->v_mps, ms->a_mps2, ms->f_drive_n,
                        ms->f_friction_n, ms->defl_m, (long long)ms->motor_counts,
                        (long long)ms->scale_counts, ms->flags);
            else
                fprintf(out, ",,,,,,,,,,");
        }
        if (want[HIL_MSG_FB]) {
            if (mf)
                fprintf(out, ",%lld,%lld,%d", (long long)mf->motor_counts,
                        (long long)mf->scale_counts, mf->flags);
            else
                fprintf(out, ",,,");
        }
        if (want[HIL_MSG_CTRL]) {
            if (mt)
                fprintf(out, ",%.12g,%.9g,%.9g,%.12g,%.9g,%.9g,%.9g,%d,%d", mt->x_ref_m,
                        mt->v_ref_mps, mt->a_ref_mps2, mt->pos_fb_m, mt->vel_fb_mps, mt->fe_m,
                        mt->u_v, mt->enabled, mt->killed);
            else
                fprintf(out, ",,,,,,,,,");
        }
        char buf[4096] = "";
        size_t off = 0;
        for (; ie < nev && ev[evorder[ie]].tick == t; ie++) {
            const hil_event_t *x = &ev[evorder[ie]];
            int w = snprintf(buf + off, sizeof buf - off, "%s%s:%s", off ? "; " : "",
                             (const char *)x->source, (const char *)x->text);
            if (w > 0 && (size_t)w < sizeof buf - off)
                off += (size_t)w;
        }
        if (want[HIL_MSG_EVENT]) {
            fputc(',', out);
            if (off)
                csv_text(out, buf);
        }
        fputc('\n', out);
    }
#undef AT
    ret = fflush(out) != 0 || ferror(out) ? hb_err_set(e, -EIO, "write error") : 0;
out:
    free(evorder);
    return ret;
}

static int export(const char *path, const char *channels, const char *axis, bool partial)
{
    struct hb_err e;
    struct runlog l;
    if (runlog_load_flags(&l, path, partial ? RUNLOG_PARTIAL : 0, &e) < 0) {
        fprintf(stderr, "hil log export: %s\n", e.msg);
        return 1;
    }
    if (l.note[0])
        fprintf(stderr, "hil log export: warning: %s\n", l.note);
    int a = 0;
    /* The first axis has no name in the log (its channels are the one-axis ones):
     * x, the first of SCEN_AXIS_NAMES, is it unless a further axis is called so. */
    if (axis && (a = runlog_axis(&l, axis)) < 0 && !strcmp(axis, "x"))
        a = 0;
    else if (axis && a < 0) {
        char have[64] = "x (the first)";
        for (int i = 1; i < l.naxes; i++)
            snprintf(have + strlen(have), sizeof have - strlen(have), ", %s", l.ax[i].name);
        fprintf(stderr, "hil log export: --axis %s: %s has no such axis (%s)\n", axis, path,
                l.naxes > 1 ? have : "one axis only");
        runlog_free(&l);
        return 1;
    }
    if (l.naxes > 1 && !axis)
        fprintf(stderr, "hil log export: note: the log has %d axes; this exports the first "
                        "(--axis %s for the other)\n",
                l.naxes, l.ax[1].name);
    struct runlog v;
    runlog_axis_view(&l, a, &v);
    int rc = logexport_csv(&v, channels, stdout, &e);
    if (rc < 0)
        fprintf(stderr, "hil log export: %s\n", e.msg);
    runlog_free(&l);
    return rc < 0 ? 1 : 0;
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
    const char *channels = "cmd,drive,state,fb,ctrl,event", *axis = NULL;
    bool partial = false;
    const struct cliopt opts[] = {{"channels", 'c', CLIOPT_STR, &channels, NULL, NULL},
                                  {"axis", 0, CLIOPT_STR, &axis, NULL, NULL},
                                  {"partial", 0, CLIOPT_FLAG, &partial, NULL, NULL},
                                  {0}};
    int first = cliopt_parse("hil log export", argc - 1, argv + 1, opts, usage);
    if (first < 0)
        return first == CLIOPT_HELP ? 0 : 1;
    if (first != argc - 2) {
        fprintf(stderr, "hil log export: expected one RUN.lcm\n");
        return 1;
    }
    return export(argv[first + 1], channels, axis, partial);
}
