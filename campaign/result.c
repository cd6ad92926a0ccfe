/* campaign: the results of cases (result.json, the metrics of summary.json) and the
 * inproc engine. */
#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "campaign/campaign.h"
#include "metrics/metrics.h"
#include "rundir/outdir.h"
#include "rundir/resolved.h"
#include "metrics/xy.h"
#include "loop/loop.h"
#include "scenario/scenario.h"

void campaign_case_dir(int i, char *out, size_t len)
{
    snprintf(out, len, "cases/%05d", i);
}

static const char *status_name(enum campaign_status s)
{
    return s == CAMPAIGN_OK ? "ok" : s == CAMPAIGN_FAILED ? "failed" : "todo";
}

static const char *json_kind(const json_t *v)
{
    return json_is_number(v)    ? "a number"
           : json_is_boolean(v) ? "true or false"
           : json_is_string(v)  ? "a string"
           : json_is_array(v)   ? "a list"
                                : "an object";
}

/* A metric's value as campaign text: numbers shortest, true/false, strings as they
 * are, "" for null or absent. A value of another type than the key has (a tampered
 * or foreign file: "fe_peak_um": "oops") is -EINVAL, never copied into the results;
 * the message names the key and the types, not the value. */
static int value_text(const char *key, json_t *v, char *out, size_t len, struct hb_err *e)
{
    out[0] = 0;
    if (!v || json_is_null(v))
        return 0;
    enum campaign_summary_type t = campaign_summary_type(key);
    if (t == CAMPAIGN_SUM_NUMBER && json_is_integer(v))
        snprintf(out, len, "%lld", (long long)json_integer_value(v));
    else if (t == CAMPAIGN_SUM_NUMBER && json_is_real(v))
        campaign_fmt_num(json_real_value(v), out, len);
    else if (t == CAMPAIGN_SUM_BOOL && json_is_boolean(v))
        snprintf(out, len, "%s", json_is_true(v) ? "true" : "false");
    else if (t == CAMPAIGN_SUM_STRING && json_is_string(v))
        snprintf(out, len, "%s", json_string_value(v));
    else
        return hb_err_set(e, -EINVAL, "%s is %s where summary.json has %s", key, json_kind(v),
                           t == CAMPAIGN_SUM_NUMBER   ? "a number"
                           : t == CAMPAIGN_SUM_BOOL   ? "true or false"
                           : t == CAMPAIGN_SUM_STRING ? "a string"
                                                      : "no single value");
    return 0;
}

int campaign_result_metrics(const struct campaign *c, const char *dir, int i,
                            struct campaign_result *r, struct hb_err *e)
{
    for (int m = 0; m < c->nmetrics; m++)
        r->metric[m][0] = 0;
    char cd[32], rel[64];
    campaign_case_dir(i, cd, sizeof cd);
    snprintf(rel, sizeof rel, "%s/summary.json", cd);
    json_t *root;
    int rc = campaign_json_read(dir, rel, &root, e);
    if (rc == -ENOENT)
        return hb_err_set(e, -ENOENT, "%s/%s: no summary.json", dir, rel);
    if (rc < 0)
        return -EINVAL;
    if (!json_is_object(root)) {
        json_decref(root);
        return hb_err_set(e, -EINVAL, "%s/%s: not a JSON object", dir, rel);
    }
    for (int m = 0; m < c->nmetrics && rc == 0; m++)
        rc = value_text(c->metrics[m], json_object_get(root, c->metrics[m]), r->metric[m],
                        sizeof r->metric[m], e);
    /* fe_peak_um is null exactly when no frame was in the motion's window (metrics/metrics.c):
     * the run ended well and measured nothing, which is not a result. */
    json_t *peak = json_object_get(root, "fe_peak_um");
    bool moved = json_is_number(peak);
    char unused[40];
    if (rc == 0)
        rc = value_text("fe_peak_um", peak, unused, sizeof unused, e);
    json_decref(root);
    if (rc < 0) {
        for (int m = 0; m < c->nmetrics; m++)
            r->metric[m][0] = 0;
        return hb_err_prefix(e, rc, "%s/%s", dir, rel);
    }
    if (!moved)
        return hb_err_set(e, -ENODATA,
                           "no motion: %s/%s has no following error (fe_peak_um %s): no frame "
                           "of the run was in the motion's window",
                           dir, rel, peak ? "is null" : "is missing");
    return 0;
}

int campaign_result_load(const struct campaign *c, const char *dir, int i,
                         struct campaign_result *r, struct hb_err *e)
{
    memset(r, 0, sizeof *r);
    char cd[32], rel[64];
    campaign_case_dir(i, cd, sizeof cd);
    snprintf(rel, sizeof rel, "%s/result.json", cd);
    json_t *root;
    int rc = campaign_json_read(dir, rel, &root, e);
    if (rc == -ENOENT)
        return 0;
    /* Not whole (a power cut after the rename, as campaign_result_write says), not
     * JSON, not ours: not a result, whatever it is. */
    if (rc < 0)
        return rc == -ENOTDIR ? rc : -EINVAL;
    /* Each key with its type, as campaign_result_write writes them; a message names the
     * key and the types, never a value. */
    static const struct {
        const char *key;
        json_type type;
        bool needed;
    } keys[] = {{"case", JSON_INTEGER, true},     {"status", JSON_STRING, true},
                {"attempts", JSON_INTEGER, true}, {"engine", JSON_STRING, true},
                {"wall_s", JSON_REAL, false},     {"host", JSON_STRING, false},
                {"log", JSON_STRING, false},      {"error", JSON_STRING, false}};
    rc = 0;
    if (!json_is_object(root))
        rc = hb_err_set(e, -EINVAL, "%s/%s: not a JSON object", dir, rel);
    for (size_t k = 0; rc == 0 && k < sizeof keys / sizeof keys[0]; k++) {
        json_t *v = json_object_get(root, keys[k].key);
        bool typed = v && (json_typeof(v) == keys[k].type ||
                           (keys[k].type == JSON_REAL && json_is_number(v)));
        if (!v && keys[k].needed)
            rc = hb_err_set(e, -EINVAL, "%s/%s: no '%s'", dir, rel, keys[k].key);
        else if (v && !typed)
            rc = hb_err_set(e, -EINVAL, "%s/%s: '%s' is not %s", dir, rel, keys[k].key,
                             keys[k].type == JSON_INTEGER ? "an integer"
                             : keys[k].type == JSON_REAL  ? "a number"
                                                          : "a string");
    }
    const char *st = "", *eng = "", *host = "", *log = "", *err = "";
    json_int_t kase = -1, attempts = 0;
    double wall = NAN;
    if (rc == 0)
        json_unpack(root, "{s:I,s:s,s:I,s:s,s?F,s?s,s?s,s?s}", "case", &kase, "status", &st,
                    "attempts", &attempts, "engine", &eng, "wall_s", &wall, "host", &host,
                    "log", &log, "error", &err);
    enum campaign_status status = !strcmp(st, "ok")       ? CAMPAIGN_OK
                                  : !strcmp(st, "failed") ? CAMPAIGN_FAILED
                                                          : CAMPAIGN_TODO;
    if (rc == 0 && kase != i)
        rc = hb_err_set(e, -EINVAL, "%s/%s: another case's result (case %lld)", dir, rel,
                         (long long)kase);
    else if (rc == 0 && status == CAMPAIGN_TODO)
        rc = hb_err_set(e, -EINVAL, "%s/%s: its status is neither ok nor failed", dir, rel);
    if (rc < 0) {
        json_decref(root);
        return rc;
    }
    r->status = status;
    r->attempts = (int)attempts;
    campaign_engine_parse(eng, &r->engine);
    r->wall_s = wall;
    snprintf(r->host, sizeof r->host, "%s", host);
    snprintf(r->log, sizeof r->log, "%s", log);
    snprintf(r->error, sizeof r->error, "%s", err);
    json_decref(root);
    /* The metrics come from the case's summary.json every time, so that a campaign
     * whose metrics list grew reports the new ones without running anything again. */
    if (r->status == CAMPAIGN_OK) {
        struct hb_err me;
        if (campaign_result_metrics(c, dir, i, r, &me) < 0) {
            r->status = CAMPAIGN_FAILED;
            snprintf(r->error, sizeof r->error, "%.250s", me.msg);
        }
    }
    return 1;
}

int campaign_result_write(const struct campaign *c, const char *dir, int i,
                          const struct campaign_result *r, struct hb_err *e)
{
    (void)c;
    char cd[32], path[1200], tmp[1300];
    campaign_case_dir(i, cd, sizeof cd);
    snprintf(path, sizeof path, "%s/%s/result.json", dir, cd);
    snprintf(tmp, sizeof tmp, "%s/%s/.result.json.tmp", dir, cd);
    json_t *root = json_pack("{s:i,s:s,s:i,s:s,s:f,s:s,s:s,s:s}", "case", i, "status",
                             status_name(r->status), "attempts", r->attempts, "engine",
                             campaign_engine_name(r->engine), "wall_s",
                             isfinite(r->wall_s) ? r->wall_s : 0.0, "host", r->host, "log",
                             r->log, "error", r->error);
    if (!root)
        return hb_err_set(e, -ENOMEM, "result.json: out of memory");
    char *text =
        json_dumps(root, JSON_INDENT(1) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(6));
    json_decref(root);
    if (!text)
        return hb_err_set(e, -ENOMEM, "result.json: out of memory");
    int rc = 0;
    /* Afresh, never through a link left at the temporary name. */
    unlink(tmp);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    size_t n = strlen(text);
    /* Written whole, then renamed: a campaign killed at any point leaves the case either
     * done with its whole result or not done. No fsync (3-6 ms each here, in the pool's
     * path): after a power cut a result may be empty, which campaign_result_load takes
     * as not done, so the case simply runs again. */
    if (fd < 0 || write(fd, text, n) != (ssize_t)n || write(fd, "\n", 1) != 1)
        rc = hb_err_set(e, -EIO, "%s: %s", tmp, strerror(errno));
    if (fd >= 0)
        close(fd);
    free(text);
    if (!rc && rename(tmp, path) < 0)
        rc = hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
    if (rc)
        unlink(tmp);
    return rc;
}

/* ---- the inproc engine ----------------------------------------------------------- */

struct inproc {
    struct metrics m;
    struct xy xy; /* two axes: the contour figures (metrics/xy.h) */
};

static int on_frame(void *arg, const struct loop_frame *f)
{
    struct inproc *ip = arg;
    metrics_frame(&ip->m, f->state, f->ctrl);
    if (ip->xy.have && f->naxes >= 2) {
        const hil_state_t *st[2] = {f->axis_state[0], f->axis_state[1]};
        const hil_ctrl_t *ct[2] = {f->axis_ctrl[0], f->axis_ctrl[1]};
        xy_frame(&ip->xy, f->state->tick, st, ct);
    }
    return 0;
}

static void on_event(void *arg, const hil_event_t *ev)
{
    metrics_event(&((struct inproc *)arg)->m, ev);
}

int campaign_inproc_case(const struct campaign *c, int i, const char *casedir,
                         struct hb_err *e)
{
    struct scenario *s = malloc(sizeof *s);
    struct inproc *ip = calloc(1, sizeof *ip);
    FILE *f = NULL;
    int rc = -ENOMEM;
    bool loaded = false;
    char path[1200];
    if (!s || !ip) {
        hb_err_set(e, rc, "out of memory");
        goto out;
    }
    if ((rc = scenario_load(s, c->scenario, c->cases[i].set, c->cases[i].nset, e)) < 0)
        goto out;
    loaded = true;
    /* The resolved scenario and parameters, as a bench run directory has them. */
    if ((rc = outdir_write_resolved(casedir, s, "case", e)) < 0)
        goto out;
    f = NULL;
    metrics_init(&ip->m, s);
    if ((rc = xy_init(&ip->xy, s, e)) < 0)
        goto out;
    struct loop_hooks h = {on_frame, on_event, ip};
    int64_t t0 = hb_now_ns();
    int64_t n = loop_run(s, &h, e);
    if (n < 0) {
        rc = (int)n;
        goto out;
    }
    double secs = (hb_now_ns() - t0) / 1e9;
    /* The same keys as hil run's summary.json (a lockstep run: no overruns, nothing
     * lost), and which engine made it. */
    if ((rc = xy_finish(&ip->xy, e)) < 0)
        goto out;
    json_t *jo = metrics_json(&ip->m);
    int bad = !jo;
    if (jo)
        bad |= xy_json(&ip->xy, jo) < 0;
    if (jo) {
        bad |= json_object_set_new(jo, "mode", json_string("lockstep"));
        bad |= json_object_set_new(jo, "frame_hz", json_integer(s->bench.frame_hz));
        bad |= json_object_set_new(jo, "plant_hz", json_integer(s->bench.plant_hz));
        bad |= json_object_set_new(
            jo, "loop", json_string(s->ctrl.loop == SCEN_LOOP_FULL ? "full" : "semi"));
        bad |= json_object_set_new(jo, "wall_s", json_real(secs));
        bad |= json_object_set_new(jo, "x_realtime",
                                   json_real(secs > 0 ? s->bench.duration_s / secs : 0));
        bad |= json_object_set_new(jo, "engine", json_string("inproc"));
    }
    char tmp[1200];
    snprintf(path, sizeof path, "%.1000s/summary.json", casedir);
    snprintf(tmp, sizeof tmp, "%.1000s/.summary.json.tmp", casedir);
    if (bad) {
        json_decref(jo);
        rc = hb_err_set(e, -ENOMEM, "%s: out of memory", tmp);
        goto out;
    }
    if (!(f = outdir_fopen(casedir, ".summary.json.tmp", e))) {
        json_decref(jo);
        rc = -EIO;
        goto out;
    }
    rc = metrics_dump_json(jo, f);
    json_decref(jo);
    if (outdir_fclose(f, casedir, ".summary.json.tmp", e) < 0 || rc < 0 ||
        rename(tmp, path) < 0) {
        f = NULL;
        unlink(tmp);
        rc = hb_err_set(e, -EIO, "%s: cannot write", path);
        goto out;
    }
    f = NULL;
    rc = 0;
out:
    if (ip)
        xy_free(&ip->xy);
    if (loaded)
        scenario_free(s);
    free(s);
    free(ip);
    return rc;
}
