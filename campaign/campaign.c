/* campaign: the campaign file, its cases, checking them, plan.json. */
#include "campaign/campaign.h"

#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/conf.h"
#include "common/infile.h"
#include "common/rng.h"
#include "rundir/outdir.h"
#include "scenario/scenario.h"

/* Every key the summary.json of a run has, from either engine, and the JSON type its
 * value has when it is not null (metrics/metrics.c writes the first group, hil/run.c and
 * campaign_inproc_case the second; the rt.* keys only a realtime bench run).
 * tests/test_campaign.c checks this table against the files both engines write, keys
 * and types, so it cannot drift from them unnoticed. */
#define NUM CAMPAIGN_SUM_NUMBER
#define BOOL CAMPAIGN_SUM_BOOL
#define STR CAMPAIGN_SUM_STRING
#define LIST CAMPAIGN_SUM_LIST
static const struct {
    const char *key;
    enum campaign_summary_type type;
} summary_keys[] = {
    {"fe_peak_um", NUM},
    {"fe_rms_um", NUM},
    {"table_err_peak_um", NUM},
    {"step.rise_ms", NUM},
    {"step.overshoot_pct", NUM},
    {"step.settle_ms", NUM},
    {"killed", BOOL},
    {"kill_time_s", NUM},
    {"fe_at_kill_um", NUM},
    {"fault_time_s", NUM},
    {"detect_time_s", NUM},
    {"travel_after_fault_mm", NUM},
    {"overruns", NUM},
    {"lost_samples", NUM},
    {"restarts", NUM},
    {"ticks", NUM},
    /* context and timing */
    {"mode", STR},
    {"frame_hz", NUM},
    {"plant_hz", NUM},
    {"loop", STR},
    {"wall_s", NUM},
    {"x_realtime", NUM},
    /* inproc only: which engine wrote the file */
    {"engine", STR},
    /* realtime bench runs */
    {"rt.frame_latency_p50_us", NUM},
    {"rt.frame_latency_p99_us", NUM},
    {"rt.frame_latency_p99_9_us", NUM},
    {"rt.frames_measured", NUM},
    {"rt.frames_unfinished_at_next_tick", NUM},
    {"rt.release_late_max_us", NUM},
    {"rt.cycle_latency_p50_us", NUM},
    {"rt.cycle_latency_p99_us", NUM},
    {"rt.cycle_latency_p99_9_us", NUM},
    {"rt.cycles_measured", NUM},
    {"rt.cycles_unfinished_at_next_cycle", NUM},
    {"lookahead_frames", NUM},
    /* the bench's own following error, and the commanded moves */
    {"bench_fe_peak_um", NUM},
    {"bench_fe_rms_um", NUM},
    {"motion_start_s", NUM},
    {"moves", LIST},
    {"moves_not_listed", NUM},
    /* LinuxCNC as the controller (hil/linuxcnc.h) */
    {"controller", STR},
    {"linuxcnc.result", STR},
    {"linuxcnc.error", STR},
    {"linuxcnc.homed_at_s", NUM},
    {"linuxcnc.running_at_s", NUM},
    {"linuxcnc.ended_at_s", NUM},
    {"linuxcnc.messages", LIST},
    {"linuxcnc.ended_by", STR},
    {"linuxcnc.servo_periods", NUM},
    {"linuxcnc.sysv_segments_removed", NUM},
    {"linuxcnc.killed_at_shutdown", BOOL},
    {"linuxcnc.first_move_held", BOOL},
    {"linuxcnc.rt.phase_mean_us", NUM},
    {"linuxcnc.rt.phase_dev_p50_us", NUM},
    {"linuxcnc.rt.phase_dev_p99_us", NUM},
    {"linuxcnc.rt.drift_ppm", NUM},
    {"linuxcnc.rt.period_p99_us", NUM},
    {"linuxcnc.rt.period_max_us", NUM},
    {"linuxcnc.rt.period_nominal_us", NUM},
    {"linuxcnc.rt.bench_cycle_us", NUM},
    {"linuxcnc.rt.exchanges", NUM},
    {"linuxcnc.rt.periods", NUM},
    {"linuxcnc.rt.periods_skipped", NUM},
    {"linuxcnc.rt.feedback_late_share", NUM},
    {"linuxcnc.rt.feedback_late", NUM},
    {"linuxcnc.rt.feedback_stale", NUM},
    {"linuxcnc.rt.bench_cycles", NUM},
    {"linuxcnc.rt.cycles_without_command", NUM},
    {"linuxcnc.rt.cycles_without_command_share", NUM},
    {"linuxcnc.rt.commands_doubled", NUM},
    /* two axes (metrics/xy.h): the contour error and the ISO 230-4 circular test */
    {"contour.peak_um", NUM},
    {"contour.rms_um", NUM},
    {"iso230.cw.G_um", NUM},
    {"iso230.cw.G_lsq_um", NUM},
    {"iso230.cw.F_um", NUM},
    {"iso230.cw.F_max_um", NUM},
    {"iso230.cw.F_min_um", NUM},
    {"iso230.cw.ellipse_pv_um", NUM},
    {"iso230.cw.ellipse_deg", NUM},
    {"iso230.cw.contour_peak_um", NUM},
    {"iso230.cw.contour_rms_um", NUM},
    {"iso230.cw.samples", NUM},
    {"iso230.cw.spike_0_um", NUM},
    {"iso230.cw.step_0_um", NUM},
    {"iso230.cw.spike_90_um", NUM},
    {"iso230.cw.step_90_um", NUM},
    {"iso230.cw.spike_180_um", NUM},
    {"iso230.cw.step_180_um", NUM},
    {"iso230.cw.spike_270_um", NUM},
    {"iso230.cw.step_270_um", NUM},
    {"iso230.ccw.G_um", NUM},
    {"iso230.ccw.G_lsq_um", NUM},
    {"iso230.ccw.F_um", NUM},
    {"iso230.ccw.F_max_um", NUM},
    {"iso230.ccw.F_min_um", NUM},
    {"iso230.ccw.ellipse_pv_um", NUM},
    {"iso230.ccw.ellipse_deg", NUM},
    {"iso230.ccw.contour_peak_um", NUM},
    {"iso230.ccw.contour_rms_um", NUM},
    {"iso230.ccw.samples", NUM},
    {"iso230.ccw.spike_0_um", NUM},
    {"iso230.ccw.step_0_um", NUM},
    {"iso230.ccw.spike_90_um", NUM},
    {"iso230.ccw.step_90_um", NUM},
    {"iso230.ccw.spike_180_um", NUM},
    {"iso230.ccw.step_180_um", NUM},
    {"iso230.ccw.spike_270_um", NUM},
    {"iso230.ccw.step_270_um", NUM},
    {"iso230.H_um", NUM},
    {"iso230.ellipse_45", STR},
    {"iso230.scale_mismatch_ppm", NUM},
    {"iso230.scale_mismatch", BOOL},
    {"iso230.squareness_um_per_m", NUM},
    {"iso230.squareness", BOOL},
    {"iso230.servo_mismatch_ms", NUM},
    {"iso230.servo_mismatch", BOOL},
    {"iso230.backlash_x_um", NUM},
    {"iso230.backlash_x", BOOL},
    {"iso230.backlash_y_um", NUM},
    {"iso230.backlash_y", BOOL},
    {"iso230.reversal_spike_um", NUM},
    {"iso230.reversal_spike", BOOL},
    {"iso230.reversal_spike_width_deg", NUM},
    {NULL, 0}};
#undef NUM
#undef BOOL
#undef STR
#undef LIST

/* The magnitude key of each fault kind (scenario/scenario.h), "" when it has none. */
static const char *const fault_magnitude[] = {
    [SCEN_FAULT_COLLISION] = "",    [SCEN_FAULT_SATURATION] = "limit_v",
    [SCEN_FAULT_ENCODER_LOSS] = "", [SCEN_FAULT_DELAY] = "delay_ms",
    [SCEN_FAULT_NOISE] = "sigma_m", [SCEN_FAULT_DROPOUT] = "p",
    [SCEN_FAULT_STUCK] = "",
};
#define NKINDS ((int)(sizeof fault_magnitude / sizeof fault_magnitude[0]))

bool campaign_summary_key(const char *key)
{
    return campaign_summary_type(key) != CAMPAIGN_SUM_UNKNOWN;
}

enum campaign_summary_type campaign_summary_type(const char *key)
{
    for (int i = 0; summary_keys[i].key; i++)
        if (!strcmp(summary_keys[i].key, key))
            return summary_keys[i].type;
    return CAMPAIGN_SUM_UNKNOWN;
}

const char *campaign_engine_name(enum campaign_engine eng)
{
    return eng == CAMPAIGN_INPROC ? "inproc" : "bench";
}

int campaign_engine_parse(const char *s, enum campaign_engine *out)
{
    if (!strcmp(s, "bench"))
        *out = CAMPAIGN_BENCH;
    else if (!strcmp(s, "inproc"))
        *out = CAMPAIGN_INPROC;
    else
        return -EINVAL;
    return 0;
}

char *campaign_fmt_num(double v, char *buf, size_t len)
{
    if (!isfinite(v)) {
        snprintf(buf, len, isnan(v) ? "nan" : v > 0 ? "inf" : "-inf");
        return buf;
    }
    int p = 1;
    for (; p <= 17; p++) {
        snprintf(buf, len, "%.*g", p, v);
        if (strtod(buf, NULL) == v)
            break;
    }
    /* %g writes 600 with one digit as 6e+02: positional up to 16 integer digits. */
    const char *x = strchr(buf, 'e');
    if (x) {
        int exp = atoi(x + 1);
        if (exp >= 0 && exp < 16)
            snprintf(buf, len, "%.*g", exp + 1 > p ? exp + 1 : p, v);
    }
    return buf;
}

int campaign_text_check(const char *what, const char *s, struct hb_err *e)
{
    size_t at = 0;
    while (s[at] && (unsigned char)s[at] >= 0x20 && s[at] != 0x7f)
        at++;
    if (!s[at])
        return 0;
    /* The text as a message may show it: its control characters escaped, so that the
     * message itself cannot be cut into lines or move the terminal's cursor. */
    char shown[300];
    size_t n = 0;
    for (const char *p = s; *p && n + 5 < sizeof shown; p++) {
        unsigned char ch = (unsigned char)*p;
        if (ch >= 0x20 && ch != 0x7f)
            shown[n++] = (char)ch;
        else if (ch == '\n' || ch == '\t' || ch == '\r') {
            shown[n++] = '\\';
            shown[n++] = ch == '\n' ? 'n' : ch == '\t' ? 't' : 'r';
        } else
            n += (size_t)snprintf(shown + n, sizeof shown - n, "\\x%02x", ch);
    }
    shown[n] = 0;
    unsigned char bad = (unsigned char)s[at];
    const char *name = bad == '\n'   ? "a newline"
                       : bad == '\t' ? "a tab"
                       : bad == '\r' ? "a carriage return"
                                     : "a control character";
    return hb_err_set(e, -EINVAL,
                       "%s \"%s\": %s (byte 0x%02x) at character %zu: a path or name may not "
                       "hold control characters (in the Slurm job script it would end a line "
                       "and make the rest a command)",
                       what, shown, name, bad, at + 1);
}

int campaign_column(const struct campaign *c, const char *name)
{
    for (int i = 0; i < c->ncolumns; i++)
        if (!strcmp(c->columns[i], name))
            return i;
    return -1;
}

int campaign_metric(const struct campaign *c, const char *name)
{
    for (int i = 0; i < c->nmetrics; i++)
        if (!strcmp(c->metrics[i], name))
            return i;
    return -1;
}

/* ---- small text helpers ---------------------------------------------------------- */

static char *trim(char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    size_t n = strlen(s);
    while (n && (s[n - 1] == ' ' || s[n - 1] == '\t'))
        s[--n] = 0;
    return s;
}

/* Splits s (modified) at sep into at most max trimmed parts. Returns the count, or -1
 * when there are more than max or a part is empty. */
static int split(char *s, char sep, char **out, int max)
{
    int n = 0;
    for (char *p = s;;) {
        char *q = strchr(p, sep);
        if (q)
            *q = 0;
        if (n == max)
            return -1;
        out[n] = trim(p);
        if (!out[n][0])
            return -1;
        n++;
        if (!q)
            break;
        p = q + 1;
    }
    return n;
}

static bool parse_num(const char *s, double *v)
{
    char *end;
    errno = 0;
    *v = strtod(s, &end);
    return end != s && !*trim(end) && errno == 0 && isfinite(*v);
}

/* ---- building the campaign ------------------------------------------------------- */

/* One axis of the product: its values (each one text per column it sets). A fault
 * row sets up to EXTRA keys: kind, start_s, the magnitude, end_s, channel. */
#define EXTRA 5
struct axis {
    int col0, ncols;                 /* its columns */
    char keys[4][CAMPAIGN_NAME_MAX]; /* the scenario keys it sets (grid) */
    int nvals;
    char **v;     /* nvals * ncols texts */
    char **extra; /* fault rows: the sets of each value (NULL-separated list) */
    int *nextra;
};

struct build {
    struct conf conf;
    struct axis ax[CAMPAIGN_MAX_COLUMNS];
    int nax;
    char fixed[CAMPAIGN_MAX_SETS][320]; /* [set] */
    int nfixed;
    /* [random] */
    struct rnd {
        char key[CAMPAIGN_NAME_MAX];
        int normal; /* 0 uniform(a, b), 1 normal(a = mean, b = sd) */
        double a, b;
    } rnd[CAMPAIGN_MAX_COLUMNS];
    int nrnd;
    uint64_t seed;
};

static int add_column(struct campaign *c, const char *name, const struct conf_entry *en,
                      struct hb_err *e)
{
    if (campaign_column(c, name) >= 0)
        return conf_err(e, -EINVAL, en, "'%s' is an axis twice", name);
    if (c->ncolumns == CAMPAIGN_MAX_COLUMNS)
        return conf_err(e, -EINVAL, en, "more than %d value columns", CAMPAIGN_MAX_COLUMNS);
    snprintf(c->columns[c->ncolumns++], sizeof c->columns[0], "%s", name);
    return 0;
}

static void axis_free(struct axis *a)
{
    for (int i = 0; a->v && i < a->nvals * a->ncols; i++)
        free(a->v[i]);
    free(a->v);
    if (a->extra)
        for (int i = 0; i < a->nvals * EXTRA; i++)
            free(a->extra[i]);
    free(a->extra);
    free(a->nextra);
}

static int axis_alloc(struct axis *a, int nvals, bool extra)
{
    a->nvals = nvals;
    a->v = calloc((size_t)nvals * a->ncols, sizeof *a->v);
    if (extra) {
        a->extra = calloc((size_t)nvals * EXTRA, sizeof *a->extra);
        a->nextra = calloc((size_t)nvals, sizeof *a->nextra);
    }
    return a->v && (!extra || (a->extra && a->nextra)) ? 0 : -ENOMEM;
}

/* Whether two values of an axis are the same case: the same text, or the same number
 * written another way (1 and 1.0). */
static bool same_value(const char *a, const char *b)
{
    double x, y;
    return !strcmp(a, b) || (parse_num(a, &x) && parse_num(b, &y) && x == y);
}

/* A value given twice would run the same case twice under two numbers, and a report of
 * one case a cell could not tell them apart: refused, as hil sweep --vary refuses it.
 * v holds n values of ncols texts each; shown[i] is value i as the file writes it. */
static int no_repeats(const struct conf_entry *en, char *const *v, int n, int ncols,
                      char *const *shown, struct hb_err *e)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < i; j++) {
            bool same = true;
            for (int k = 0; k < ncols && same; k++)
                same = same_value(v[i * ncols + k], v[j * ncols + k]);
            if (same)
                return conf_err(e, -EINVAL, en, "value '%s' is given twice (values %d and %d)",
                                shown[i], j + 1, i + 1);
        }
    return 0;
}

/* "start:step:stop", inclusive, or a comma list. */
static int grid_values(const struct conf_entry *en, char *out[CAMPAIGN_MAX_VALUES], char *buf,
                       size_t buflen, int *n, struct hb_err *e)
{
    snprintf(buf, buflen, "%s", en->value);
    char *parts[4];
    char tmp[256];
    snprintf(tmp, sizeof tmp, "%s", en->value);
    if (!strchr(tmp, ',') && strchr(tmp, ':')) {
        double a, st, b;
        int np = split(tmp, ':', parts, 4);
        if (np != 3 || !parse_num(parts[0], &a) || !parse_num(parts[1], &st) ||
            !parse_num(parts[2], &b))
            return conf_err(e, -EINVAL, en,
                            "expected start:step:stop (three numbers) or a "
                            "list v1, v2, ...");
        if (st == 0 || (b - a) / st < -1e-9)
            return conf_err(e, -EINVAL, en, "the step does not lead from %g to %g", a, b);
        double steps = (b - a) / st;
        long k = lround(steps);
        if (fabs(steps - k) > 1e-9 * fmax(1, fabs(steps)))
            return conf_err(e, -EINVAL, en, "%g to %g is not a whole number of steps of %g", a,
                            b, st);
        if (k + 1 > CAMPAIGN_MAX_VALUES)
            return conf_err(e, -EINVAL, en, "%ld values, at most %d", k + 1,
                            CAMPAIGN_MAX_VALUES);
        /* Each value from start and its index, printed to 12 digits: 0.1 * 3 is 0.3 here,
         * not 0.30000000000000004, and the text is what every case is given. */
        size_t off = 0;
        for (long i = 0; i <= k; i++) {
            out[i] = buf + off;
            int w = snprintf(buf + off, buflen - off, "%.12g", a + i * st);
            if (w < 0 || (size_t)w + 1 >= buflen - off)
                return conf_err(e, -EINVAL, en, "too many values");
            off += (size_t)w + 1;
        }
        *n = (int)k + 1;
        return 0;
    }
    int np = split(buf, ',', out, CAMPAIGN_MAX_VALUES);
    if (np < 0)
        return conf_err(e, -EINVAL, en,
                        "expected a list v1, v2, ... (no empty values, at most "
                        "%d) or start:step:stop",
                        CAMPAIGN_MAX_VALUES);
    *n = np;
    return 0;
}

static int load_grid(struct campaign *c, struct build *b, struct hb_err *e)
{
    for (size_t i = 0; i < b->conf.n; i++) {
        struct conf_entry *en = &b->conf.v[i];
        if (strcmp(en->section, "grid"))
            continue;
        en->used = true;
        if (b->nax == CAMPAIGN_MAX_COLUMNS)
            return conf_err(e, -EINVAL, en, "too many axes");
        struct axis *a = &b->ax[b->nax];
        memset(a, 0, sizeof *a);
        char keys[256], *kp[4];
        snprintf(keys, sizeof keys, "%s", en->key);
        int nk = split(keys, '|', kp, 4);
        if (nk < 0)
            return conf_err(e, -EINVAL, en, "expected sec.key, or up to 4 keys a.k|b.k");
        a->col0 = c->ncolumns;
        a->ncols = nk;
        for (int k = 0; k < nk; k++) {
            if (!strchr(kp[k], '.'))
                return conf_err(e, -EINVAL, en, "'%s' is not a scenario key (section.key)",
                                kp[k]);
            snprintf(a->keys[k], sizeof a->keys[k], "%s", kp[k]);
            int rc = add_column(c, kp[k], en, e);
            if (rc < 0)
                return rc;
        }
        static char buf[16384];
        char *vals[CAMPAIGN_MAX_VALUES];
        int nv = 0;
        int rc = grid_values(en, vals, buf, sizeof buf, &nv, e);
        if (rc < 0)
            return rc;
        b->nax++;
        if (axis_alloc(a, nv, false) < 0)
            return hb_err_set(e, -ENOMEM, "out of memory");
        /* The values as written, for the message about a repeat (split cuts them). */
        static char shown_buf[16384];
        char *shown[CAMPAIGN_MAX_VALUES];
        size_t off = 0;
        for (int v = 0; v < nv; v++) {
            shown[v] = shown_buf + off;
            off += (size_t)snprintf(shown_buf + off, sizeof shown_buf - off, "%s", vals[v]) + 1;
            if (off >= sizeof shown_buf)
                off = sizeof shown_buf - 1;
        }
        for (int v = 0; v < nv; v++) {
            char *parts[4];
            int np = nk == 1 ? (parts[0] = vals[v], 1) : split(vals[v], '|', parts, 4);
            if (np != nk)
                return conf_err(e, -EINVAL, en, "value %d: expected %d parts a|b, one per key",
                                v + 1, nk);
            for (int k = 0; k < nk; k++)
                if (!(a->v[v * nk + k] = strdup(parts[k])))
                    return hb_err_set(e, -ENOMEM, "out of memory");
        }
        if ((rc = no_repeats(en, a->v, nv, nk, shown, e)) < 0)
            return rc;
    }
    return 0;
}

static int list_of(struct conf *cf, const char *sec, const char *key, char *buf, size_t len,
                   char **out, int max, const struct conf_entry **en_out, struct hb_err *e)
{
    const struct conf_entry *en = conf_find(cf, sec, key);
    *en_out = en;
    if (!en)
        return 0;
    snprintf(buf, len, "%s", en->value);
    int n = split(buf, ',', out, max);
    if (n < 0)
        return conf_err(e, -EINVAL, en, "expected a list v1, v2, ... (at most %d)", max);
    return n;
}

static int load_faults(struct campaign *c, struct build *b, struct hb_err *e)
{
    struct conf *cf = &b->conf;
    const struct conf_entry *ken, *sen, *en;
    char kbuf[256], sbuf[256], mbuf[NKINDS][256], secname[64] = "fault.campaign";
    char *kinds[16], *starts[64], *mags[NKINDS][64];
    int nk = list_of(cf, "faults", "kind", kbuf, sizeof kbuf, kinds, 16, &ken, e);
    if (nk < 0)
        return nk;
    bool any = false;
    for (size_t i = 0; i < cf->n; i++)
        any |= !strcmp(cf->v[i].section, "faults");
    if (!any)
        return 0;
    if (!ken)
        return hb_err_set(e, -EINVAL,
                           "%s: [faults]: no kind (a list of collision, saturation, "
                           "encoder_loss, delay, noise, dropout, stuck)",
                           c->path);
    int ns = list_of(cf, "faults", "start_s", sbuf, sizeof sbuf, starts, 64, &sen, e);
    if (ns < 0)
        return ns;
    if (!sen)
        return conf_err(e, -EINVAL, ken, "[faults] needs start_s = t1, t2, ...");
    for (int s = 0; s < ns; s++) {
        double v;
        if (!parse_num(starts[s], &v) || v < 0)
            return conf_err(e, -EINVAL, sen, "'%s' is not a time >= 0 s", starts[s]);
    }
    int rc;
    if ((rc = no_repeats(ken, kinds, nk, 1, kinds, e)) < 0 ||
        (rc = no_repeats(sen, starts, ns, 1, starts, e)) < 0)
        return rc;
    int kind[16];
    for (int k = 0; k < nk; k++) {
        kind[k] = -1;
        for (int j = 0; j < NKINDS; j++)
            if (!strcmp(kinds[k], scenario_fault_kind_name((enum scen_fault_kind)j)))
                kind[k] = j;
        if (kind[k] < 0)
            return conf_err(e, -EINVAL, ken,
                            "'%s' is not a fault kind (collision, saturation, "
                            "encoder_loss, delay, noise, dropout, stuck)",
                            kinds[k]);
    }
    int nm[NKINDS] = {0};
    for (int j = 0; j < NKINDS; j++) {
        if (!fault_magnitude[j][0])
            continue;
        const struct conf_entry *men;
        nm[j] = list_of(cf, "faults", fault_magnitude[j], mbuf[j], sizeof mbuf[j], mags[j], 64,
                        &men, e);
        if (nm[j] < 0)
            return nm[j];
        if ((rc = no_repeats(men, mags[j], nm[j], 1, mags[j], e)) < 0)
            return rc;
        bool listed = false;
        for (int k = 0; k < nk; k++)
            listed |= kind[k] == j;
        if (men && !listed)
            return conf_err(e, -EINVAL, men,
                            "the magnitude of %s faults, but kind does not "
                            "list %s",
                            scenario_fault_kind_name((enum scen_fault_kind)j),
                            scenario_fault_kind_name((enum scen_fault_kind)j));
    }
    const struct conf_entry *endn = conf_find(cf, "faults", "end_s");
    const struct conf_entry *chn = conf_find(cf, "faults", "channel");
    if ((en = conf_find(cf, "faults", "section"))) {
        if (strncmp(en->value, "fault.", 6) || !en->value[6] ||
            strlen(en->value) >= sizeof secname)
            return conf_err(e, -EINVAL, en, "expected fault.NAME");
        snprintf(secname, sizeof secname, "%.63s", en->value);
    }
    int rows = 0;
    for (int k = 0; k < nk; k++)
        rows += ns * (nm[kind[k]] ? nm[kind[k]] : 1);
    struct axis *a = &b->ax[b->nax];
    memset(a, 0, sizeof *a);
    a->col0 = c->ncolumns;
    a->ncols = 3;
    static const char *const cols[3] = {"fault.kind", "fault.start_s", "fault.magnitude"};
    for (int i = 0; i < 3; i++)
        if ((rc = add_column(c, cols[i], ken, e)) < 0)
            return rc;
    b->nax++;
    if (axis_alloc(a, rows, true) < 0)
        return hb_err_set(e, -ENOMEM, "out of memory");
    int r = 0;
    for (int k = 0; k < nk; k++) {
        int j = kind[k];
        for (int s = 0; s < ns; s++)
            for (int m = 0; m < (nm[j] ? nm[j] : 1); m++, r++) {
                const char *mag = nm[j] ? mags[j][m] : "";
                a->v[r * 3] = strdup(kinds[k]);
                a->v[r * 3 + 1] = strdup(starts[s]);
                a->v[r * 3 + 2] = strdup(mag);
                char set[400];
                int n = 0;
                /* kind and start_s, the magnitude, then end_s and channel where the kind
                 * takes them (channel: the feedback faults only, as scenario.c reads it). */
                snprintf(set, sizeof set, "%s.kind=%s", secname, kinds[k]);
                a->extra[r * EXTRA + n++] = strdup(set);
                snprintf(set, sizeof set, "%s.start_s=%s", secname, starts[s]);
                a->extra[r * EXTRA + n++] = strdup(set);
                if (mag[0]) {
                    snprintf(set, sizeof set, "%s.%s=%s", secname, fault_magnitude[j], mag);
                    a->extra[r * EXTRA + n++] = strdup(set);
                }
                if (endn) {
                    snprintf(set, sizeof set, "%s.end_s=%s", secname, endn->value);
                    a->extra[r * EXTRA + n++] = strdup(set);
                }
                if (chn && j >= SCEN_FAULT_ENCODER_LOSS) {
                    snprintf(set, sizeof set, "%s.channel=%s", secname, chn->value);
                    a->extra[r * EXTRA + n++] = strdup(set);
                }
                a->nextra[r] = n;
            }
    }
    for (size_t i = 0; i < cf->n; i++) {
        if (strcmp(cf->v[i].section, "faults") || cf->v[i].used)
            continue;
        return conf_err(e, -EINVAL, &cf->v[i],
                        "unknown key (kind, start_s, limit_v, delay_ms, "
                        "sigma_m, p, end_s, channel, section)");
    }
    return 0;
}

/* uniform(lo, hi) | uniform(nom +- tol) | uniform(nom +- pct%) | normal(mean, sd) */
static int parse_dist(const struct conf_entry *en, struct rnd *d, struct hb_err *e)
{
    char buf[256];
    snprintf(buf, sizeof buf, "%s", en->value);
    char *s = trim(buf), *open = strchr(s, '('), *close = strrchr(s, ')');
    if (!open || !close || close < open || *trim(close + 1))
        goto bad;
    *open = 0;
    *close = 0;
    char *fn = trim(s), *args = open + 1;
    if (!strcmp(fn, "normal"))
        d->normal = 1;
    else if (strcmp(fn, "uniform"))
        goto bad;
    char *pm = strstr(args, "+-");
    if (pm && !d->normal) {
        *pm = 0;
        char *tol = trim(pm + 2);
        size_t n = strlen(tol);
        bool pct = n && tol[n - 1] == '%';
        if (pct)
            tol[n - 1] = 0;
        double nom, t;
        if (!parse_num(args, &nom) || !parse_num(tol, &t) || t < 0)
            goto bad;
        double half = pct ? fabs(nom) * t / 100 : t;
        d->a = nom - half;
        d->b = nom + half;
    } else {
        char *p[2];
        if (split(args, ',', p, 2) != 2 || !parse_num(p[0], &d->a) || !parse_num(p[1], &d->b))
            goto bad;
        if (d->normal ? d->b < 0 : d->b < d->a)
            return conf_err(e, -EINVAL, en,
                            d->normal ? "the standard deviation is negative"
                                      : "hi is below lo");
    }
    return 0;
bad:
    return conf_err(e, -EINVAL, en,
                    "expected uniform(lo, hi), uniform(nominal +- tol), "
                    "uniform(nominal +- pct%%) or normal(mean, sd)");
}

static int load_random(struct campaign *c, struct build *b, struct hb_err *e)
{
    struct conf *cf = &b->conf;
    bool any = false;
    for (size_t i = 0; i < cf->n; i++)
        any |= !strcmp(cf->v[i].section, "random");
    if (!any)
        return 0;
    long samples = 0, seed = 1;
    int rc = conf_int(cf, "random", "samples", &samples, e);
    if (rc < 0)
        return rc;
    const struct conf_entry *sen = conf_find(cf, "random", "samples");
    if (!sen)
        return hb_err_set(e, -EINVAL, "%s: [random]: no samples (how many cases to draw)",
                           c->path);
    if (samples < 1 || samples > CAMPAIGN_MAX_CASES)
        return conf_err(e, -EINVAL, sen, "expected 1 to %d", CAMPAIGN_MAX_CASES);
    if ((rc = conf_int(cf, "random", "seed", &seed, e)) < 0)
        return rc;
    b->seed = (uint64_t)seed;
    c->samples = samples;
    c->random_from = c->ncolumns;
    for (size_t i = 0; i < cf->n; i++) {
        struct conf_entry *en = &cf->v[i];
        if (strcmp(en->section, "random") || !strcmp(en->key, "samples") ||
            !strcmp(en->key, "seed"))
            continue;
        en->used = true;
        if (!strchr(en->key, '.'))
            return conf_err(e, -EINVAL, en,
                            "not a scenario key (section.key), nor samples or "
                            "seed");
        struct rnd *d = &b->rnd[b->nrnd];
        memset(d, 0, sizeof *d);
        snprintf(d->key, sizeof d->key, "%s", en->key);
        if ((rc = parse_dist(en, d, e)) < 0 || (rc = add_column(c, en->key, en, e)) < 0)
            return rc;
        b->nrnd++;
    }
    if (!b->nrnd)
        return conf_err(e, -EINVAL, sen,
                        "[random] has no key to draw (sec.key = uniform(...))");
    return add_column(c, "sample", sen, e);
}

static int report_col(const struct campaign *c, const struct conf_entry *en, const char *name,
                      struct hb_err *e)
{
    if (campaign_column(c, name) < 0)
        return conf_err(e, -EINVAL, en, "'%s' is not an axis of this campaign", name);
    return 0;
}

static int report_metric(const struct campaign *c, const struct conf_entry *en,
                         const char *name, struct hb_err *e)
{
    if (campaign_metric(c, name) < 0)
        return conf_err(e, -EINVAL, en, "'%s' is not in [campaign] metrics", name);
    return 0;
}

/* A report that puts one case in each cell: no two cases may share the values of its
 * axes (another axis varies as well, and the cell could not show both). */
static int one_per_cell(const struct campaign *c, const struct conf_entry *en,
                        const char **cols, int n, struct hb_err *e)
{
    int k[4];
    for (int j = 0; j < n; j++)
        k[j] = campaign_column(c, cols[j]);
    /* Sorting would be faster; campaigns with reports of one case a cell are small
     * enough (a heat map of 10^4 cells is 5 * 10^7 comparisons at most). */
    for (int a = 0; a < c->ncases; a++)
        for (int b = a + 1; b < c->ncases; b++) {
            bool same = true;
            for (int j = 0; j < n && same; j++)
                same = !strcmp(c->cases[a].val[k[j]], c->cases[b].val[k[j]]);
            if (same)
                return conf_err(e, -EINVAL, en,
                                "cases %d and %d fall into the same cell: "
                                "other axes vary too (a report of one case a "
                                "cell needs its axes to be the only ones)",
                                a, b);
        }
    return 0;
}

static int col_eq_val(const struct campaign *c, const struct conf_entry *en, char *col,
                      size_t clen, char *val, size_t vlen, struct hb_err *e)
{
    const char *eq = strrchr(en->value, '=');
    if (!eq || eq == en->value || !eq[1])
        return conf_err(e, -EINVAL, en, "expected AXIS=VALUE, e.g. controller.loop=full");
    snprintf(col, clen, "%.*s", (int)(eq - en->value), en->value);
    snprintf(val, vlen, "%s", eq + 1);
    int k = campaign_column(c, col);
    if (k < 0)
        return conf_err(e, -EINVAL, en, "'%s' is not an axis of this campaign", col);
    for (int i = 0; i < c->ncases; i++)
        if (!strcmp(c->cases[i].val[k], val))
            return 0;
    return conf_err(e, -EINVAL, en, "no case has %s = %s", col, val);
}

/* The report sections' names, in the order of enum campaign_report_kind. */
static const char *const report_kinds[] = {"heatmap", "matrix", "histogram", "crossing",
                                           "curve"};

/* The kind of report a section is ([heatmap] or [heatmap.NAME], ...), *name its NAME
 * ("" for none); -1 for a section that is no report. */
static int report_kind(const char *sec, const char **name)
{
    int kind = -1;
    for (int k = 0; k < 5; k++) {
        size_t l = strlen(report_kinds[k]);
        if (!strncmp(sec, report_kinds[k], l) && (!sec[l] || sec[l] == '.')) {
            kind = k;
            *name = sec[l] ? sec + l + 1 : "";
        }
    }
    return kind;
}

/* A report's section as it is read: the campaign, its file, the section and the
 * section's first entry (for the messages about the section as a whole). */
struct report_sec {
    const struct campaign *c;
    struct conf *cf;
    const char *sec;
    const struct conf_entry *first;
};

/* A required key of the section into dst (too long for it: an error, not a cut), *en
 * its entry. Returns 0 or negative errno (message in e). */
static int need_str(const struct report_sec *s, const char *key, char *dst, size_t len,
                    const struct conf_entry **en, struct hb_err *e)
{
    if (!(*en = conf_find(s->cf, s->sec, key)))
        return hb_err_set(e, -EINVAL, "%s:%d: [%s]: no %s", s->c->path, s->first->line, s->sec,
                           key);
    int rc = conf_str(s->cf, s->sec, key, dst, len, e);
    return rc < 0 ? rc : 0;
}

/* A required key whose value the caller reads from (*en)->value: at most 255
 * characters, as need_str. */
static int need(const struct report_sec *s, const char *key, const struct conf_entry **en,
                struct hb_err *e)
{
    char v[256];
    return need_str(s, key, v, sizeof v, en, e);
}

/* [heatmap]: the axes x and y and a metric, one case a cell. */
static int load_heatmap(const struct report_sec *s, struct campaign_report *r,
                        struct hb_err *e)
{
    const struct conf_entry *en;
    int rc;
    if ((rc = need_str(s, "x", r->x, sizeof r->x, &en, e)) < 0 ||
        (rc = report_col(s->c, en, r->x, e)) < 0 ||
        (rc = need_str(s, "y", r->y, sizeof r->y, &en, e)) < 0 ||
        (rc = report_col(s->c, en, r->y, e)) < 0 ||
        (rc = need_str(s, "metric", r->metric, sizeof r->metric, &en, e)) < 0 ||
        (rc = report_metric(s->c, en, r->metric, e)) < 0)
        return rc;
    const char *cols[2] = {r->x, r->y};
    return one_per_cell(s->c, s->first, cols, 2, e);
}

/* [matrix]: rows, 1 to 3 axes (outer first), an optional axis cols and cells, 1 to 4
 * metrics; one case a cell. */
static int load_matrix(const struct report_sec *s, struct campaign_report *r, struct hb_err *e)
{
    const struct conf_entry *en;
    char buf[256], *p[4];
    int rc;
    if ((rc = need(s, "rows", &en, e)) < 0)
        return rc;
    snprintf(buf, sizeof buf, "%s", en->value);
    r->nrows = split(buf, ',', p, 3);
    if (r->nrows < 1)
        return conf_err(e, -EINVAL, en, "expected 1 to 3 axes");
    const char *cols[4];
    for (int i = 0; i < r->nrows; i++) {
        snprintf(r->rows[i], sizeof r->rows[i], "%s", p[i]);
        if ((rc = report_col(s->c, en, r->rows[i], e)) < 0)
            return rc;
        cols[i] = r->rows[i];
    }
    int ncols = r->nrows;
    if ((rc = conf_str(s->cf, s->sec, "cols", r->cols, sizeof r->cols, e)) < 0)
        return rc;
    if ((en = conf_find(s->cf, s->sec, "cols"))) {
        if ((rc = report_col(s->c, en, r->cols, e)) < 0)
            return rc;
        cols[ncols++] = r->cols;
    }
    if ((rc = need(s, "cells", &en, e)) < 0)
        return rc;
    snprintf(buf, sizeof buf, "%s", en->value);
    r->ncells = split(buf, ',', p, 4);
    if (r->ncells < 1)
        return conf_err(e, -EINVAL, en, "expected 1 to 4 metrics");
    for (int i = 0; i < r->ncells; i++) {
        snprintf(r->cells[i], sizeof r->cells[i], "%s", p[i]);
        if ((rc = report_metric(s->c, en, r->cells[i], e)) < 0)
            return rc;
    }
    return one_per_cell(s->c, s->first, cols, ncols, e);
}

/* [histogram]: a metric, an optional limit (a case passes at or below it) and the
 * number of bins (30 unless given). */
static int load_histogram(const struct report_sec *s, struct campaign_report *r,
                          struct hb_err *e)
{
    const struct conf_entry *en;
    int rc;
    if ((rc = need_str(s, "metric", r->metric, sizeof r->metric, &en, e)) < 0 ||
        (rc = report_metric(s->c, en, r->metric, e)) < 0)
        return rc;
    if ((rc = conf_double(s->cf, s->sec, "limit", &r->limit, e)) < 0)
        return rc;
    r->have_limit = rc == 1;
    long bins = 30;
    if ((rc = conf_int(s->cf, s->sec, "bins", &bins, e)) < 0)
        return rc;
    if (bins < 2 || bins > 1000)
        return conf_err(e, -EINVAL, conf_find(s->cf, s->sec, "bins"), "expected 2 to 1000");
    r->bins = (int)bins;
    return 0;
}

/* [crossing]: the axis along which, a metric, and worse and than, two values
 * (AXIS=VALUE) of one axis; one case a cell. */
static int load_crossing(const struct report_sec *s, struct campaign_report *r,
                         struct hb_err *e)
{
    const struct conf_entry *en;
    int rc;
    if ((rc = need_str(s, "along", r->x, sizeof r->x, &en, e)) < 0 ||
        (rc = report_col(s->c, en, r->x, e)) < 0 ||
        (rc = need_str(s, "metric", r->metric, sizeof r->metric, &en, e)) < 0 ||
        (rc = report_metric(s->c, en, r->metric, e)) < 0)
        return rc;
    if ((rc = need(s, "worse", &en, e)) < 0 ||
        (rc = col_eq_val(s->c, en, r->worse_col, sizeof r->worse_col, r->worse_val,
                         sizeof r->worse_val, e)) < 0)
        return rc;
    if ((rc = need(s, "than", &en, e)) < 0 ||
        (rc = col_eq_val(s->c, en, r->than_col, sizeof r->than_col, r->than_val,
                         sizeof r->than_val, e)) < 0)
        return rc;
    if (strcmp(r->worse_col, r->than_col))
        return conf_err(e, -EINVAL, en, "worse and than must name the same axis");
    const char *cols[2] = {r->x, r->worse_col};
    return one_per_cell(s->c, s->first, cols, 2, e);
}

/* [curve]: x, a numeric axis, a metric and an optional axis series (a curve for each of
 * its values); one case a point. */
static int load_curve(const struct report_sec *s, struct campaign_report *r, struct hb_err *e)
{
    const struct campaign *c = s->c;
    const struct conf_entry *en;
    int rc;
    if ((rc = need_str(s, "x", r->x, sizeof r->x, &en, e)) < 0 ||
        (rc = report_col(c, en, r->x, e)) < 0)
        return rc;
    int cx = campaign_column(c, r->x);
    for (int i = 0; i < c->ncases; i++) {
        char *end;
        strtod(c->cases[i].val[cx], &end);
        if (end == c->cases[i].val[cx] || *end)
            return conf_err(e, -EINVAL, en,
                            "a curve's x must be a numeric axis: case %d has %s = %s", i, r->x,
                            c->cases[i].val[cx]);
    }
    if ((rc = need_str(s, "metric", r->metric, sizeof r->metric, &en, e)) < 0 ||
        (rc = report_metric(c, en, r->metric, e)) < 0)
        return rc;
    if ((rc = conf_str(s->cf, s->sec, "series", r->y, sizeof r->y, e)) < 0)
        return rc;
    const char *cols[2] = {r->x, r->y};
    int ncols = 1;
    if ((en = conf_find(s->cf, s->sec, "series"))) {
        if ((rc = report_col(c, en, r->y, e)) < 0)
            return rc;
        ncols = 2;
    }
    return one_per_cell(c, s->first, cols, ncols, e);
}

/* Every key of the report's section is one its kind knows (else an error naming it);
 * each is marked used, so that campaign_load's check for unknown keys passes them. */
static int check_report_keys(struct conf *cf, const char *sec, int kind, struct hb_err *e)
{
    static const char *const known[5][6] = {{"x", "y", "metric"},
                                            {"rows", "cols", "cells"},
                                            {"metric", "limit", "bins"},
                                            {"along", "metric", "worse", "than"},
                                            {"x", "metric", "series"}};
    for (size_t i = 0; i < cf->n; i++) {
        struct conf_entry *x = &cf->v[i];
        if (strcmp(x->section, sec))
            continue;
        bool ok = false;
        for (int k = 0; known[kind][k]; k++)
            ok |= !strcmp(known[kind][k], x->key);
        if (!ok)
            return conf_err(e, -EINVAL, x, "unknown key of a [%s] report", report_kinds[kind]);
        x->used = true;
    }
    return 0;
}

/* The reports: after the cases exist (they check the axes against them). */
static int load_reports(struct campaign *c, struct conf *cf, struct hb_err *e)
{
    char names[64][64];
    size_t ns = conf_sections(cf, "", names, 64);
    for (size_t n = 0; n < ns; n++) {
        const char *nm = "";
        int kind = report_kind(names[n], &nm);
        if (kind < 0)
            continue;
        struct report_sec s = {.c = c, .cf = cf, .sec = names[n]};
        for (size_t i = 0; i < cf->n && !s.first; i++)
            if (!strcmp(cf->v[i].section, s.sec))
                s.first = &cf->v[i];
        if (c->nreports == CAMPAIGN_MAX_REPORTS)
            return conf_err(e, -EINVAL, s.first, "more than %d reports", CAMPAIGN_MAX_REPORTS);
        struct campaign_report *r = &c->reports[c->nreports++];
        memset(r, 0, sizeof *r);
        r->kind = (enum campaign_report_kind)kind;
        r->line = s.first->line;
        snprintf(r->name, sizeof r->name, "%s", nm);
        int rc = 0;
        switch (r->kind) {
        case CAMPAIGN_HEATMAP:
            rc = load_heatmap(&s, r, e);
            break;
        case CAMPAIGN_MATRIX:
            rc = load_matrix(&s, r, e);
            break;
        case CAMPAIGN_HISTOGRAM:
            rc = load_histogram(&s, r, e);
            break;
        case CAMPAIGN_CROSSING:
            rc = load_crossing(&s, r, e);
            break;
        case CAMPAIGN_CURVE:
            rc = load_curve(&s, r, e);
            break;
        }
        if (rc < 0 || (rc = check_report_keys(cf, s.sec, kind, e)) < 0)
            return rc;
    }
    return 0;
}

static int expand(struct campaign *c, struct build *b, struct hb_err *e)
{
    long n = c->samples;
    for (int a = 0; a < b->nax; a++) {
        n *= b->ax[a].nvals;
        if (n > CAMPAIGN_MAX_CASES)
            break;
    }
    if (n > CAMPAIGN_MAX_CASES)
        return hb_err_set(e, -EINVAL, "%s: more than %d cases", c->path, CAMPAIGN_MAX_CASES);
    c->cases = calloc((size_t)n, sizeof *c->cases);
    if (!c->cases)
        return hb_err_set(e, -ENOMEM, "out of memory");
    c->ncases = (int)n;
    for (long i = 0; i < n; i++) {
        struct campaign_case *k = &c->cases[i];
        k->val = calloc((size_t)c->ncolumns, sizeof *k->val);
        k->set = calloc(CAMPAIGN_MAX_SETS, sizeof *k->set);
        if (!k->val || !k->set)
            return hb_err_set(e, -ENOMEM, "out of memory");
        for (int f = 0; f < b->nfixed; f++)
            k->set[k->nset++] = strdup(b->fixed[f]);
        /* Mixed radix: the sample innermost, the last axis next, the first outermost. */
        long rest = i / c->samples, sample = i % c->samples;
        int idx[CAMPAIGN_MAX_COLUMNS];
        for (int a = b->nax - 1; a >= 0; a--) {
            idx[a] = (int)(rest % b->ax[a].nvals);
            rest /= b->ax[a].nvals;
        }
        for (int a = 0; a < b->nax; a++) {
            struct axis *ax = &b->ax[a];
            for (int j = 0; j < ax->ncols; j++)
                k->val[ax->col0 + j] = strdup(ax->v[idx[a] * ax->ncols + j]);
            if (ax->extra) {
                for (int j = 0; j < ax->nextra[idx[a]]; j++)
                    k->set[k->nset++] = strdup(ax->extra[idx[a] * EXTRA + j]);
            } else {
                for (int j = 0; j < ax->ncols; j++) {
                    char set[400];
                    snprintf(set, sizeof set, "%s=%s", ax->keys[j],
                             ax->v[idx[a] * ax->ncols + j]);
                    k->set[k->nset++] = strdup(set);
                }
            }
        }
        for (int r = 0; r < b->nrnd; r++) {
            /* Keyed by (seed, sample, key index): the same sample draws the same values
             * at every grid point, and nothing depends on the order cases run in. */
            struct rnd *d = &b->rnd[r];
            double v = d->normal ? d->a + d->b * rng_gauss(b->seed, sample, RNG_STREAM_USER + r)
                                 : d->a + (d->b - d->a) *
                                              rng_uniform(b->seed, sample, RNG_STREAM_USER + r);
            char txt[64], set[320];
            snprintf(txt, sizeof txt, "%.10g", v);
            snprintf(set, sizeof set, "%s=%s", d->key, txt);
            k->val[c->random_from + r] = strdup(txt);
            k->set[k->nset++] = strdup(set);
        }
        if (b->nrnd) {
            char txt[32];
            snprintf(txt, sizeof txt, "%ld", sample);
            k->val[c->ncolumns - 1] = strdup(txt);
        }
        for (int j = 0; j < c->ncolumns; j++)
            if (!k->val[j])
                return hb_err_set(e, -ENOMEM, "out of memory");
        for (int j = 0; j < k->nset; j++)
            if (!k->set[j])
                return hb_err_set(e, -ENOMEM, "out of memory");
    }
    return 0;
}

/* The name makes the default directory, runs/campaign-NAME: it must be one path
 * component of its own, or that directory would lie outside runs/ (../../x) or be
 * hidden. en is the [campaign] name entry, NULL when the name is the file's stem. */
static int check_name(const struct campaign *c, const struct conf_entry *en, struct hb_err *e)
{
    char where[700];
    if (en)
        snprintf(where, sizeof where, "%s: [campaign] name", en->origin);
    else
        snprintf(where, sizeof where,
                 "%s: the campaign's name (the file's, as no [campaign] "
                 "name is given)",
                 c->path);
    int rc = campaign_text_check(where, c->name, e);
    if (rc < 0)
        return rc;
    const char *why = !c->name[0]            ? "is empty"
                      : strchr(c->name, '/') ? "holds a '/'"
                      : c->name[0] == '.'    ? "starts with a '.'"
                                             : NULL;
    if (!why)
        return 0;
    return hb_err_set(e, -EINVAL,
                       "%s = '%s' %s: a campaign's name is one path component (it names the "
                       "directory runs/campaign-NAME), not empty, without '/' and not starting "
                       "with '.'%s",
                       where, c->name, why, en ? "" : "; set [campaign] name");
}

int campaign_load(struct campaign *c, const char *path, struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    snprintf(c->path, sizeof c->path, "%s", path);
    c->samples = 1;
    struct build *b = calloc(1, sizeof *b);
    if (!b)
        return hb_err_set(e, -ENOMEM, "out of memory");
    int rc = conf_load(&b->conf, path, e);
    if (rc < 0) {
        free(b);
        return rc;
    }
    struct conf *cf = &b->conf;
    const struct conf_entry *en = conf_find(cf, "campaign", "scenario");
    if (!en) {
        rc = hb_err_set(e, -EINVAL,
                         "%s: [campaign]: no scenario (the base scenario file, "
                         "relative to this file)",
                         path);
        goto out;
    }
    char sp[1024];
    conf_path(cf, en, sp, sizeof sp);
    if (!realpath(sp, c->scenario)) {
        rc = conf_err(e, -ENOENT, en, "cannot open %s: %s", sp, strerror(errno));
        goto out;
    }
    /* name: default the file's stem */
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    snprintf(c->name, sizeof c->name, "%.*s", (int)strcspn(base, "."), base);
    if ((rc = conf_str(cf, "campaign", "name", c->name, sizeof c->name, e)) < 0 ||
        (rc = check_name(c, conf_find(cf, "campaign", "name"), e)) < 0)
        goto out;
    if ((en = conf_find(cf, "campaign", "engine"))) {
        if (campaign_engine_parse(en->value, &c->engine) < 0) {
            rc = conf_err(e, -EINVAL, en, "expected bench or inproc");
            goto out;
        }
        c->engine_given = true;
    }
    if (!(en = conf_find(cf, "campaign", "metrics"))) {
        rc = hb_err_set(e, -EINVAL,
                         "%s: [campaign]: no metrics (summary.json keys, e.g. "
                         "metrics = fe_peak_um, fe_rms_um)",
                         path);
        goto out;
    }
    {
        char buf[256], *m[CAMPAIGN_MAX_METRICS];
        snprintf(buf, sizeof buf, "%s", en->value);
        int nm = split(buf, ',', m, CAMPAIGN_MAX_METRICS);
        if (nm < 0) {
            rc = conf_err(e, -EINVAL, en, "expected a list of at most %d summary.json keys",
                          CAMPAIGN_MAX_METRICS);
            goto out;
        }
        for (int i = 0; i < nm; i++) {
            if (!campaign_summary_key(m[i])) {
                rc = conf_err(e, -EINVAL, en,
                              "'%s' is not a summary.json key (e.g. fe_peak_um, "
                              "fe_rms_um, table_err_peak_um, killed, "
                              "detect_time_s, travel_after_fault_mm)",
                              m[i]);
                goto out;
            }
            if (campaign_summary_type(m[i]) == CAMPAIGN_SUM_LIST) {
                rc = conf_err(e, -EINVAL, en,
                              "'%s' is a list in summary.json, not one value a column of "
                              "campaign.csv can hold",
                              m[i]);
                goto out;
            }
            if (campaign_metric(c, m[i]) >= 0) {
                rc = conf_err(e, -EINVAL, en, "'%s' twice", m[i]);
                goto out;
            }
            snprintf(c->metrics[c->nmetrics++], sizeof c->metrics[0], "%s", m[i]);
        }
    }
    for (size_t i = 0; i < cf->n; i++) {
        struct conf_entry *x = &cf->v[i];
        if (!strcmp(x->section, "set")) {
            x->used = true;
            if (!strchr(x->key, '.')) {
                rc = conf_err(e, -EINVAL, x, "not a scenario key (section.key)");
                goto out;
            }
            if (b->nfixed == CAMPAIGN_MAX_SETS - 8) {
                rc = conf_err(e, -EINVAL, x, "too many keys in [set]");
                goto out;
            }
            snprintf(b->fixed[b->nfixed++], sizeof b->fixed[0], "%s=%s", x->key, x->value);
        }
    }
    c->random_from = 0;
    if ((rc = load_grid(c, b, e)) < 0 || (rc = load_faults(c, b, e)) < 0)
        goto out;
    c->random_from = c->ncolumns;
    if ((rc = load_random(c, b, e)) < 0)
        goto out;
    /* A key both fixed and an axis, or on two axes: which value would win is a matter
     * of order, so it is refused. */
    for (int i = 0; i < c->ncolumns; i++)
        for (int f = 0; f < b->nfixed; f++) {
            size_t l = strlen(c->columns[i]);
            if (!strncmp(b->fixed[f], c->columns[i], l) && b->fixed[f][l] == '=') {
                rc = hb_err_set(e, -EINVAL, "%s: %s is both in [set] and an axis", path,
                                 c->columns[i]);
                goto out;
            }
        }
    if (b->nfixed + b->nax * EXTRA + b->nrnd > CAMPAIGN_MAX_SETS) {
        rc = hb_err_set(e, -EINVAL, "%s: more than %d scenario keys a case", path,
                         CAMPAIGN_MAX_SETS);
        goto out;
    }
    if ((rc = expand(c, b, e)) < 0 || (rc = load_reports(c, cf, e)) < 0)
        goto out;
    for (size_t i = 0; i < cf->n; i++) {
        const struct conf_entry *x = &cf->v[i];
        if (x->used)
            continue;
        if (!strcmp(x->section, "campaign")) {
            rc = conf_err(e, -EINVAL, x, "unknown key (scenario, name, engine, metrics)");
            goto out;
        }
        rc = conf_err(e, -EINVAL, x,
                      "unknown %s (sections: campaign, set, grid, faults, "
                      "random, heatmap, matrix, histogram, crossing, curve)",
                      strcmp(x->section, "random") ? "section or key" : "key");
        goto out;
    }
    rc = 0;
out:
    for (int a = 0; a < b->nax; a++)
        axis_free(&b->ax[a]);
    conf_free(cf);
    free(b);
    if (rc < 0)
        campaign_free(c);
    return rc;
}

void campaign_free(struct campaign *c)
{
    for (int i = 0; c->cases && i < c->ncases; i++) {
        struct campaign_case *k = &c->cases[i];
        for (int j = 0; k->val && j < c->ncolumns; j++)
            free(k->val[j]);
        for (int j = 0; k->set && j < k->nset; j++)
            free(k->set[j]);
        free(k->val);
        free(k->set);
    }
    free(c->cases);
    c->cases = NULL;
    c->ncases = 0;
}

/* "a=1, b=2" of a case, for messages. */
static void case_label(const struct campaign *c, int i, char *out, size_t len)
{
    size_t off = 0;
    out[0] = 0;
    for (int j = 0; j < c->ncolumns && off < len; j++)
        off += (size_t)snprintf(out + off, len - off, "%s%s=%s", j ? ", " : "", c->columns[j],
                                c->cases[i].val[j]);
}

int campaign_check(const struct campaign *c, enum campaign_engine eng, struct hb_err *e)
{
    for (int i = 0; i < c->ncases; i++) {
        struct scenario *s = malloc(sizeof *s);
        if (!s)
            return hb_err_set(e, -ENOMEM, "out of memory");
        struct hb_err se;
        int rc = scenario_load(s, c->scenario, c->cases[i].set, c->cases[i].nset, &se);
        char label[400];
        case_label(c, i, label, sizeof label);
        if (rc < 0) {
            free(s);
            return hb_err_set(e, -EINVAL, "%s: case %d (%s): %s", c->path, i, label, se.msg);
        }
        const char *why = NULL;
        if (eng == CAMPAIGN_INPROC && s->bench.mode != SCEN_LOCKSTEP)
            why =
                "is a realtime run: inproc is the lockstep loop of loop/ (use --engine bench)";
        else if (eng == CAMPAIGN_INPROC && s->iod.driver != SCEN_DRV_SHMWIRE)
            why = "uses another I/O driver than shmwire: inproc is the shmwire bench in one "
                  "process (use --engine bench)";
        scenario_free(s);
        free(s);
        if (why)
            return hb_err_set(e, -EINVAL, "%s: case %d (%s) %s", c->path, i, label, why);
    }
    return 0;
}

/* ---- plan.json ------------------------------------------------------------------- */

FILE *campaign_fopen_read(const char *path)
{
    int fd = open(path, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    FILE *f = fd >= 0 ? fdopen(fd, "r") : NULL;
    if (!f && fd >= 0)
        close(fd);
    return f;
}

int campaign_json_read(const char *dir, const char *rel, json_t **out, struct hb_err *e)
{
    *out = NULL;
    char path[PATH_MAX];
    if ((size_t)snprintf(path, sizeof path, "%s/%s", dir, rel) >= sizeof path)
        return hb_err_set(e, -ENAMETOOLONG, "%s/%s: name too long", dir, rel);
    struct stat st;
    if (lstat(path, &st) < 0)
        return hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
    /* The directories below dir, as O_NOFOLLOW sees only the last component. */
    size_t base = strlen(dir) + 1;
    for (char *sl = strchr(path + base, '/'); sl; sl = strchr(sl + 1, '/')) {
        *sl = 0;
        bool link = lstat(path, &st) == 0 && S_ISLNK(st.st_mode);
        if (link)
            return hb_err_set(e, -ENOTDIR,
                               "%s: is a symbolic link: not followed (the campaign made it a "
                               "directory; remove it)",
                               path);
        *sl = '/';
    }
    uint8_t *buf;
    size_t len;
    int rc = infile_read_own(path, INFILE_MAX_DATA, &buf, &len, e);
    if (rc < 0)
        return rc;
    json_error_t je;
    json_t *root = json_loadb((const char *)buf, len, JSON_REJECT_DUPLICATES, &je);
    free(buf);
    if (!root)
        return hb_err_set(e, -EINVAL, "%s: not valid JSON (line %d, column %d)", path, je.line,
                           je.column);
    *out = root;
    return 0;
}

static json_t *strings(char *const *v, int n)
{
    json_t *a = json_array();
    for (int i = 0; a && i < n; i++)
        json_array_append_new(a, json_string(v[i]));
    return a;
}

int campaign_plan_write(const struct campaign *c, const char *dir, struct hb_err *e)
{
    json_t *cases = json_array(), *cols = json_array(), *mets = json_array();
    for (int i = 0; i < c->ncolumns; i++)
        json_array_append_new(cols, json_string(c->columns[i]));
    for (int i = 0; i < c->nmetrics; i++)
        json_array_append_new(mets, json_string(c->metrics[i]));
    for (int i = 0; i < c->ncases; i++)
        json_array_append_new(cases, json_pack("{s:o,s:o}", "val",
                                               strings(c->cases[i].val, c->ncolumns), "set",
                                               strings(c->cases[i].set, c->cases[i].nset)));
    json_t *root = json_pack("{s:i,s:s,s:s,s:s,s:s,s:o,s:o,s:i,s:I,s:o}", "version", 1,
                             "campaign", c->path, "name", c->name, "scenario", c->scenario,
                             "engine", campaign_engine_name(c->engine), "columns", cols,
                             "metrics", mets, "random_from", c->random_from, "samples",
                             (json_int_t)c->samples, "cases", cases);
    if (!root)
        return hb_err_set(e, -ENOMEM, "plan.json: out of memory");
    char path[1200], tmp[1300], name[64];
    snprintf(path, sizeof path, "%s/plan.json", dir);
    snprintf(name, sizeof name, "plan.json.tmp%d", (int)getpid());
    snprintf(tmp, sizeof tmp, "%s/%s", dir, name);
    FILE *f = outdir_fopen(dir, name, e);
    if (!f) {
        json_decref(root);
        return -EIO;
    }
    int rc = json_dumpf(root, f, JSON_INDENT(1) | JSON_PRESERVE_ORDER);
    json_decref(root);
    if (outdir_fclose(f, dir, name, e) < 0 || rc < 0 || rename(tmp, path) < 0) {
        unlink(tmp);
        return hb_err_set(e, -EIO, "%s: cannot write", path);
    }
    return 0;
}

static int str_array(json_t *a, char ***out, int *n, int max)
{
    if (!json_is_array(a) || (int)json_array_size(a) > max)
        return -EINVAL;
    *n = (int)json_array_size(a);
    *out = calloc(max > 0 ? (size_t)max : 1, sizeof **out);
    if (!*out)
        return -ENOMEM;
    for (int i = 0; i < *n; i++) {
        const char *s = json_string_value(json_array_get(a, i));
        if (!s || !((*out)[i] = strdup(s)))
            return -EINVAL;
    }
    return 0;
}

int campaign_plan_load(struct campaign *c, const char *dir, struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    char path[1200];
    snprintf(path, sizeof path, "%s/plan.json", dir);
    json_t *root;
    int lrc = campaign_json_read(dir, "plan.json", &root, e);
    if (lrc == -ENOENT)
        return hb_err_set(e, -ENOENT, "%s: no such file", path);
    if (lrc < 0)
        return -EINVAL;
    json_error_t je;
    const char *cp, *name, *scen, *eng;
    json_t *cols, *mets, *cases;
    json_int_t from, samples;
    int rc = -EINVAL;
    if (json_unpack_ex(root, &je, 0, "{s:s,s:s,s:s,s:s,s:o,s:o,s:I,s:I,s:o}", "campaign", &cp,
                       "name", &name, "scenario", &scen, "engine", &eng, "columns", &cols,
                       "metrics", &mets, "random_from", &from, "samples", &samples, "cases",
                       &cases) < 0) {
        hb_err_set(e, -EINVAL, "%s: %s", path, je.text);
        goto out;
    }
    snprintf(c->path, sizeof c->path, "%s", cp);
    snprintf(c->name, sizeof c->name, "%s", name);
    snprintf(c->scenario, sizeof c->scenario, "%s", scen);
    campaign_engine_parse(eng, &c->engine);
    c->random_from = (int)from;
    c->samples = (long)samples;
    if (!json_is_array(cols) || json_array_size(cols) > CAMPAIGN_MAX_COLUMNS ||
        !json_is_array(mets) || json_array_size(mets) > CAMPAIGN_MAX_METRICS ||
        !json_is_array(cases) || json_array_size(cases) > CAMPAIGN_MAX_CASES) {
        hb_err_set(e, -EINVAL, "%s: columns, metrics or cases malformed", path);
        goto out;
    }
    c->ncolumns = (int)json_array_size(cols);
    for (int i = 0; i < c->ncolumns; i++)
        snprintf(c->columns[i], sizeof c->columns[i], "%s",
                 json_string_value(json_array_get(cols, i)) ?: "");
    c->nmetrics = (int)json_array_size(mets);
    for (int i = 0; i < c->nmetrics; i++)
        snprintf(c->metrics[i], sizeof c->metrics[i], "%s",
                 json_string_value(json_array_get(mets, i)) ?: "");
    c->ncases = (int)json_array_size(cases);
    c->cases = calloc(c->ncases ? (size_t)c->ncases : 1, sizeof *c->cases);
    if (!c->cases) {
        rc = hb_err_set(e, -ENOMEM, "out of memory");
        goto out;
    }
    for (int i = 0; i < c->ncases; i++) {
        json_t *k = json_array_get(cases, i);
        int nv = 0;
        if (str_array(json_object_get(k, "val"), &c->cases[i].val, &nv, c->ncolumns) < 0 ||
            nv != c->ncolumns ||
            str_array(json_object_get(k, "set"), &c->cases[i].set, &c->cases[i].nset,
                      CAMPAIGN_MAX_SETS) < 0) {
            c->ncases = i + 1;
            hb_err_set(e, -EINVAL, "%s: case %d malformed", path, i);
            goto out;
        }
    }
    rc = 0;
out:
    json_decref(root);
    if (rc < 0)
        campaign_free(c);
    return rc;
}

int campaign_plan_compare(const struct campaign *c, const char *dir, struct hb_err *e)
{
    struct campaign old;
    struct hb_err le;
    int rc = campaign_plan_load(&old, dir, &le);
    if (rc == -ENOENT)
        return 0;
    if (rc < 0)
        return hb_err_set(e, -EEXIST, "%s", le.msg);
    rc = 0;
    if (strcmp(old.scenario, c->scenario))
        rc = hb_err_set(e, -EEXIST, "%s holds a campaign of %s, not %s", dir, old.scenario,
                         c->scenario);
    else if (old.ncases != c->ncases)
        rc = hb_err_set(e, -EEXIST, "%s holds a campaign of %d cases, this one has %d", dir,
                         old.ncases, c->ncases);
    for (int i = 0; !rc && i < c->ncases; i++) {
        bool same = old.cases[i].nset == c->cases[i].nset;
        for (int j = 0; same && j < c->cases[i].nset; j++)
            same = !strcmp(old.cases[i].set[j], c->cases[i].set[j]);
        if (!same)
            rc = hb_err_set(e, -EEXIST,
                             "%s holds another campaign: its case %d was run with "
                             "other values",
                             dir, i);
    }
    if (rc)
        hb_err_prefix(e, rc, "%s", "resume");
    campaign_free(&old);
    return rc;
}
