/* test_campaign: hil campaign (campaign/campaign.h).
 *
 * The campaign file and its cases (library calls), then whole campaigns through the
 * hil command: --jobs 1 against --jobs 2, a real one-node Slurm (munged, slurmctld,
 * slurmd from Debian's slurm-wlm, started under the build directory by
 * tests/slurm/cluster.sh) against --jobs 2, a campaign killed with SIGKILL and run
 * again, a Slurm job cancelled with scancel and submitted again, a case that fails,
 * and the bench engine (each case a full multi-process hil run) against the inproc
 * engine on a sample of cases. The Slurm side is Slurm's own code: sbatch, squeue,
 * scancel and its job arrays are not ours. */
#include <dirent.h>
#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include "campaign/campaign.h"
#include "tests/check.h"
#include "harness/proc.h"

static char hil[300], base[256];
static char log_[65536];

/* hil campaign ARGS... (NULL-terminated), output into log_. */
static int campaign(double timeout_s, ...)
{
    char *argv[40] = {hil, "campaign"};
    int n = 2;
    va_list ap;
    va_start(ap, timeout_s);
    for (char *a; (a = va_arg(ap, char *)) && n < 39;)
        argv[n++] = a;
    va_end(ap);
    argv[n] = NULL;
    return proc_run(argv, log_, sizeof log_, timeout_s);
}

/* Splits one CSV line (with "..." fields) into fields; returns the count. */
static int csv_split(const char *line, char f[][256], int max)
{
    int n = 0;
    const char *p = line;
    while (n < max) {
        size_t k = 0;
        bool q = *p == '"';
        if (q)
            p++;
        while (*p && (q || (*p != ',' && *p != '\n'))) {
            if (q && *p == '"') {
                if (p[1] == '"')
                    p++;
                else {
                    q = false;
                    p++;
                    continue;
                }
            }
            if (k < 255)
                f[n][k++] = *p;
            p++;
        }
        f[n++][k] = 0;
        if (*p != ',')
            break;
        p++;
    }
    return n;
}

/* campaign.csv without its timing columns (the last two: wall_s, host), rows joined;
 * only the rows with status ok when ok_only. */
static void csv_metrics(const char *dir, char *out, size_t len, bool ok_only)
{
    char path[400], line[8192];
    snprintf(path, sizeof path, "%s/campaign.csv", dir);
    out[0] = 0;
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    size_t off = 0;
    static char fld[64][256];
    int status = -1;
    while (fgets(line, sizeof line, f)) {
        int n = csv_split(line, fld, 64);
        if (status < 0)
            for (int i = 0; i < n; i++)
                if (!strcmp(fld[i], "status"))
                    status = i;
        if (ok_only && status >= 0 && strcmp(fld[status], "ok") &&
            strcmp(fld[status], "status"))
            continue;
        for (int i = 0; i < n - 2 && off < len; i++)
            off += (size_t)snprintf(out + off, len - off, "%s%s", i ? "," : "", fld[i]);
        if (off < len)
            off += (size_t)snprintf(out + off, len - off, "\n");
    }
    fclose(f);
}

/* The CSV field of a case's row under a header name ("" when absent). */
static void csv_get(const char *dir, int kase, const char *col, char *out, size_t len)
{
    char path[400], line[8192];
    snprintf(path, sizeof path, "%s/campaign.csv", dir);
    out[0] = 0;
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    static char hdr[64][256], fld[64][256];
    int nh = 0, k = -1;
    while (fgets(line, sizeof line, f)) {
        if (!nh) {
            nh = csv_split(line, hdr, 64);
            for (int i = 0; i < nh; i++)
                if (!strcmp(hdr[i], col))
                    k = i;
            continue;
        }
        int n = csv_split(line, fld, 64);
        if (k >= 0 && k < n && atoi(fld[0]) == kase)
            snprintf(out, len, "%s", fld[k]);
    }
    fclose(f);
}

static int count_results(const char *dir, int ncases)
{
    int n = 0;
    for (int i = 0; i < ncases; i++) {
        char p[400];
        snprintf(p, sizeof p, "%s/cases/%05d/result.json", dir, i);
        n += access(p, F_OK) == 0;
    }
    return n;
}

static int lines_of(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return 0;
    int n = 0, ch;
    while ((ch = fgetc(f)) != EOF)
        n += ch == '\n';
    fclose(f);
    return n;
}

struct stamp {
    bool done;
    ino_t ino;
    struct timespec mtime;
};

static void stamps(const char *dir, int ncases, struct stamp *s)
{
    for (int i = 0; i < ncases; i++) {
        char p[400];
        struct stat sb;
        snprintf(p, sizeof p, "%s/cases/%05d/result.json", dir, i);
        s[i].done = stat(p, &sb) == 0;
        s[i].ino = s[i].done ? sb.st_ino : 0;
        s[i].mtime = s[i].done ? sb.st_mtim : (struct timespec){0};
    }
}

/* Finished before, untouched after: the same file, one start in attempts.log. */
static int repeated(const char *dir, int ncases, const struct stamp *before, char *why,
                    size_t len)
{
    struct stamp after[64];
    stamps(dir, ncases, after);
    for (int i = 0; i < ncases; i++) {
        if (!before[i].done)
            continue;
        char p[400];
        snprintf(p, sizeof p, "%s/cases/%05d/attempts.log", dir, i);
        if (!after[i].done || after[i].ino != before[i].ino ||
            after[i].mtime.tv_sec != before[i].mtime.tv_sec ||
            after[i].mtime.tv_nsec != before[i].mtime.tv_nsec || lines_of(p) != 1) {
            snprintf(why, len, "case %d was finished before and was %s", i,
                     after[i].done ? "run again" : "lost");
            return 1;
        }
    }
    return 0;
}

/* Whether nothing holds the campaign's lock: every process a campaign starts inherits
 * it, so a free lock means nothing it started is left running. */
static bool lock_free(const char *dir)
{
    char p[400];
    snprintf(p, sizeof p, "%s/campaign.lock", dir);
    int fd = open(p, O_RDWR);
    if (fd < 0)
        return true;
    bool ok = flock(fd, LOCK_EX | LOCK_NB) == 0;
    close(fd);
    return ok;
}

/* summary.json of two runs: every key equal (as text), the timing keys apart. */
static int same_summary(const char *a, const char *b, char *why, size_t len)
{
    json_error_t je;
    json_t *x = json_load_file(a, 0, &je), *y = json_load_file(b, 0, &je);
    int rc = 0;
    if (!x || !y) {
        snprintf(why, len, "%s or %s does not parse", a, b);
        rc = 1;
        goto out;
    }
    const char *k;
    json_t *v;
    json_object_foreach(x, k, v)
    {
        if (!strcmp(k, "wall_s") || !strcmp(k, "x_realtime") || !strcmp(k, "engine"))
            continue;
        json_t *w = json_object_get(y, k);
        char *s1 = json_dumps(v, JSON_ENCODE_ANY),
             *s2 = w ? json_dumps(w, JSON_ENCODE_ANY) : NULL;
        if (!s2 || strcmp(s1, s2)) {
            snprintf(why, len, "%s: %s vs %s", k, s1, s2 ? s2 : "(absent)");
            rc = 1;
        }
        free(s1);
        free(s2);
        if (rc)
            break;
    }
out:
    json_decref(x);
    json_decref(y);
    return rc;
}

/* Every key of a summary.json is one campaign_summary_key knows, its value of the type
 * campaign_summary_type says (or null). */
static int keys_known(const char *path, char *why, size_t len)
{
    json_error_t je;
    json_t *x = json_load_file(path, 0, &je);
    if (!x) {
        snprintf(why, len, "%s does not parse", path);
        return 1;
    }
    const char *k;
    json_t *v;
    int rc = 0;
    json_object_foreach(x, k, v)
    {
        enum campaign_summary_type t = campaign_summary_type(k);
        bool typed = json_is_null(v) || (t == CAMPAIGN_SUM_NUMBER && json_is_number(v)) ||
                     (t == CAMPAIGN_SUM_BOOL && json_is_boolean(v)) ||
                     (t == CAMPAIGN_SUM_STRING && json_is_string(v)) ||
                     (t == CAMPAIGN_SUM_LIST && json_is_array(v));
        if (!rc && !campaign_summary_key(k)) {
            snprintf(why, len, "%s: key %s is not in campaign.c's summary_keys", path, k);
            rc = 1;
        } else if (!rc && !typed) {
            snprintf(why, len, "%s: key %s has another type than summary_keys says", path, k);
            rc = 1;
        }
    }
    json_decref(x);
    return rc;
}

/* Sets key of the JSON object in path to v (stolen), with jansson. */
static int json_patch(const char *path, const char *key, json_t *v)
{
    json_error_t je;
    json_t *x = json_load_file(path, 0, &je);
    int rc =
        x && json_object_set_new(x, key, v) == 0 && json_dump_file(x, path, JSON_INDENT(2)) == 0
            ? 0
            : -1;
    if (!x)
        json_decref(v);
    json_decref(x);
    return rc;
}

static int write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return -1;
    fputs(text, f);
    return fclose(f);
}

/* The lines of path, without their newlines, into l[]; returns the count (-1: none). */
static int read_lines(const char *path, char l[][4096], int max)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    int n = 0;
    while (n < max && fgets(l[n], sizeof l[0], f))
        l[n][strcspn(l[n], "\n")] = 0, n++;
    fclose(f);
    return n;
}

/* The stand-ins for Slurm's sbatch and squeue that the job-script cases put first on
 * PATH: sbatch records its arguments and runs the script's own shell (sh, not ours)
 * with the exec of hil turned into a printf of its words, one a line, in the directory
 * sandbox/: whatever else the script would run runs there too. It submits nothing;
 * squeue then says the job has ended. */
static int fake_slurm(const char *bin)
{
    char p[400];
    snprintf(p, sizeof p, "%s/sandbox", bin);
    if (mkdir(bin, 0755) < 0 || mkdir(p, 0755) < 0)
        return -1;
    snprintf(p, sizeof p, "%s/sbatch", bin);
    if (write_file(
            p, "#!/bin/sh\n"
               "d=$(dirname \"$0\")\n"
               "printf '%s\\n' \"$@\" > \"$d/sbatch.args\"\n"
               "for script; do :; done\n"
               "sed 's/^exec /printf \"%s\\\\n\" /' \"$script\" > \"$d/job.sh\"\n"
               "(cd \"$d/sandbox\" && SLURM_ARRAY_TASK_ID=0 sh ../job.sh) > \"$d/words.txt\"\n"
               "echo 4242\n") < 0 ||
        chmod(p, 0755) < 0)
        return -1;
    snprintf(p, sizeof p, "%s/squeue", bin);
    if (write_file(p, "#!/bin/sh\nexit 0\n") < 0 || chmod(p, 0755) < 0)
        return -1;
    return 0;
}

/* campaign_load of a campaign file written from text; the message into e. */
static int load_text(const char *text, struct hb_err *e)
{
    char path[400];
    snprintf(path, sizeof path, "%s/bad.ini", base);
    write_file(path, text);
    struct campaign c;
    int rc = campaign_load(&c, path, e);
    if (rc == 0)
        campaign_free(&c);
    return rc;
}

#define SCEN "scenario = " /* the base scenario, absolute, for files in base/ */

int main(void)
{
    snprintf(base, sizeof base, "/tmp/hil-test-campaign-%d", (int)getpid());
    mkdir(base, 0755);
    proc_bin("hil", hil, sizeof hil);
    /* absolute: some cases run it from another directory */
    char hil_abs[PATH_MAX];
    if (realpath(hil, hil_abs) && strlen(hil_abs) < sizeof hil)
        snprintf(hil, sizeof hil, "%s", hil_abs);
    char why[1024], a[400], b[400], p[700];
    static char csv1[1 << 20], csv2[1 << 20];
    char cwd[512];
    if (!getcwd(cwd, sizeof cwd))
        return 1;
    char scen_line[700];
    snprintf(scen_line, sizeof scen_line, SCEN "%s/scenarios/paper/table2-1.ini\n", cwd);

    CHECK_CASE("a campaign file expands to the product of its axes, first axis outermost")
    {
        struct campaign c;
        struct hb_err e;
        int rc = campaign_load(&c, "scenarios/campaigns/fig10-map.ini", &e);
        CHECK(rc == 0, "%s", e.msg);
        if (rc)
            break;
        CHECK(c.ncases == 42, "%d cases", c.ncases);
        CHECK(c.ncolumns == 2 && !strcmp(c.columns[0], "fault.delay.delay_ms") &&
                  !strcmp(c.columns[1], "controller.loop"),
              "columns %s %s", c.columns[0], c.columns[1]);
        /* 0:0.25:5 is 21 values, printed from the index (0.75, not 0.7500000001) */
        CHECK(!strcmp(c.cases[1].val[0], "0") && !strcmp(c.cases[1].val[1], "full"),
              "case 1: %s %s", c.cases[1].val[0], c.cases[1].val[1]);
        CHECK(!strcmp(c.cases[7].val[0], "0.75") && !strcmp(c.cases[7].val[1], "full"),
              "case 7: %s %s", c.cases[7].val[0], c.cases[7].val[1]);
        CHECK(!strcmp(c.cases[41].val[0], "5"), "case 41: %s", c.cases[41].val[0]);
        bool set = false;
        for (int j = 0; j < c.cases[7].nset; j++)
            set |= !strcmp(c.cases[7].set[j], "fault.delay.delay_ms=0.75");
        CHECK(set, "case 7 sets fault.delay.delay_ms=0.75");
        CHECK(c.nreports == 2 && c.reports[0].kind == CAMPAIGN_HEATMAP &&
                  c.reports[1].kind == CAMPAIGN_CROSSING,
              "reports");
        campaign_free(&c);
    }

    CHECK_CASE("a fault matrix makes one row per kind, start and magnitude")
    {
        struct campaign c;
        struct hb_err e;
        int rc = campaign_load(&c, "tests/campaigns/t40.ini", &e);
        CHECK(rc == 0, "%s", e.msg);
        if (rc)
            break;
        CHECK(c.ncases == 40, "%d cases", c.ncases);
        /* case 8: semi, the third fault row (delay 1 ms), sample 0 */
        int k = campaign_column(&c, "fault.kind"), m = campaign_column(&c, "fault.magnitude");
        CHECK(k >= 0 && m >= 0 && !strcmp(c.cases[8].val[k], "delay") &&
                  !strcmp(c.cases[8].val[m], "1"),
              "case 8: %s %s", k >= 0 ? c.cases[8].val[k] : "?",
              m >= 0 ? c.cases[8].val[m] : "?");
        bool d = false, kind = false;
        for (int j = 0; j < c.cases[8].nset; j++) {
            d |= !strcmp(c.cases[8].set[j], "fault.collision.delay_ms=1");
            kind |= !strcmp(c.cases[8].set[j], "fault.collision.kind=delay");
        }
        CHECK(d && kind, "case 8 sets the fault's kind and delay");
        CHECK(campaign_check(&c, CAMPAIGN_INPROC, &e) == 0, "%s", e.msg);
        campaign_free(&c);
    }

    CHECK_CASE("random axes replay exactly and stay within their bounds")
    {
        struct campaign c1, c2;
        struct hb_err e;
        int r1 = campaign_load(&c1, "scenarios/campaigns/monte-carlo.ini", &e);
        int r2 = campaign_load(&c2, "scenarios/campaigns/monte-carlo.ini", &e);
        CHECK(r1 == 0 && r2 == 0, "%s", e.msg);
        if (r1 || r2)
            break;
        CHECK(c1.ncases == 2000, "%d cases", c1.ncases);
        int km = campaign_column(&c1, "plant.mass_kg"),
            kf = campaign_column(&c1, "plant.fc_neg_n");
        double sum = 0, lo = 1e9, hi = -1e9;
        bool same = true, in = true;
        for (int i = 0; i < c1.ncases; i++) {
            for (int j = 0; j < c1.ncolumns; j++)
                same &= !strcmp(c1.cases[i].val[j], c2.cases[i].val[j]);
            double mkg = atof(c1.cases[i].val[km]), fc = atof(c1.cases[i].val[kf]);
            sum += mkg;
            lo = mkg < lo ? mkg : lo;
            hi = mkg > hi ? mkg : hi;
            in &= mkg >= 70 && mkg <= 80 && fc <= -59.2 * 0.9 && fc >= -59.2 * 1.1;
        }
        CHECK(same, "two loads draw the same values");
        CHECK(in, "every value within its tolerance");
        /* uniform on 70..80: the mean of 2000 within 5 standard errors (0.065) of 75, and
         * the extremes near the bounds */
        CHECK_NEAR(sum / c1.ncases, 75, 5 * 10 / sqrt(12) / sqrt(2000));
        CHECK(lo < 70.1 && hi > 79.9, "range %g..%g", lo, hi);
        campaign_free(&c1);
        campaign_free(&c2);
    }

    CHECK_CASE("errors name the campaign file's line and what would be right")
    {
        struct hb_err e;
        char t[2048];
        snprintf(t, sizeof t, "[campaign]\n%smetrics = fe_peak\n", scen_line);
        CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:3") && strstr(e.msg, "fe_peak") &&
                  strstr(e.msg, "summary.json"),
              "%s", e.msg);
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\n[grid]\nfault.x.delay_ms = 0:0.3:1\n",
                 scen_line);
        CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:5") &&
                  strstr(e.msg, "whole number"),
              "%s", e.msg);
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\n[grid]\ncontroller.kp = 1, 2\n"
                 "[heatmap]\nx = controller.kp\ny = controller.kv\nmetric = fe_peak_um\n",
                 scen_line);
        CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:8") &&
                  strstr(e.msg, "controller.kv"),
              "%s", e.msg);
        snprintf(t, sizeof t, "[campaign]\n%smetrics = fe_peak_um\n[gird]\ncontroller.kp = 1\n",
                 scen_line);
        CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:5") && strstr(e.msg, "unknown"),
              "%s", e.msg);
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\n[random]\nsamples = 3\n"
                 "plant.mass_kg = gauss(75, 1)\n",
                 scen_line);
        CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:6") &&
                  strstr(e.msg, "normal(mean, sd)"),
              "%s", e.msg);
        /* a scenario key the scenario does not know: checked case by case */
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\n[grid]\ncontroller.kq = 1, 2\n",
                 scen_line);
        struct campaign c;
        snprintf(p, sizeof p, "%s/bad.ini", base);
        write_file(p, t);
        int rc = campaign_load(&c, p, &e);
        CHECK(rc == 0, "%s", e.msg);
        if (rc == 0) {
            CHECK(campaign_check(&c, CAMPAIGN_BENCH, &e) < 0 && strstr(e.msg, "case 0") &&
                      strstr(e.msg, "kq"),
                  "%s", e.msg);
            campaign_free(&c);
        }
    }

    CHECK_CASE("a value given twice on an axis is refused as hil sweep --vary refuses it: "
               "a list, a number written twice, a gain set, start:step:stop, the fault matrix")
    {
        static const char *const bad[][3] = {
            {"[grid]\ncontroller.loop = semi, semi\n", "bad.ini:5",
             "value 'semi' is given twice"},
            {"[grid]\ncontroller.kp = 10, 20, 1e1\n", "bad.ini:5",
             "value '1e1' is given twice"},
            {"[grid]\ncontroller.kp|controller.kv = 70|200, 90|150, 70|200.0\n", "bad.ini:5",
             "value '70|200.0' is given twice (values 1 and 3)"},
            /* the 12 significant digits every case is given cannot tell 1e12 from
             * 1e12 + 0.5 */
            {"[grid]\ncontroller.kp = 1e12:0.5:1000000000001\n", "bad.ini:5",
             "value '1e+12' is given twice (values 1 and 2)"},
            {"[faults]\nkind = collision, collision\nstart_s = 1\n", "bad.ini:5",
             "value 'collision' is given twice"},
            {"[faults]\nkind = delay\nstart_s = 1, 2, 1\ndelay_ms = 1\n", "bad.ini:6",
             "value '1' is given twice (values 1 and 3)"},
            {"[faults]\nkind = delay\nstart_s = 1\ndelay_ms = 1, 1.0\n", "bad.ini:7",
             "value '1.0' is given twice"}};
        for (int k = 0; k < 7; k++) {
            struct hb_err e = {0};
            char t[2048];
            snprintf(t, sizeof t, "[campaign]\n%smetrics = fe_peak_um\n%s", scen_line,
                     bad[k][0]);
            CHECK(load_text(t, &e) < 0 && strstr(e.msg, bad[k][1]) && strstr(e.msg, bad[k][2]),
                  "%s: %s", bad[k][0], e.msg);
        }
        /* through the command: rc 2, before anything is made */
        char t[2048], ini[400], d[400];
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\n[grid]\ncontroller.loop = semi, semi\n",
                 scen_line);
        snprintf(ini, sizeof ini, "%s/twice.ini", base);
        snprintf(d, sizeof d, "%s/twice", base);
        write_file(ini, t);
        int st = campaign(60, ini, "--out", d, NULL);
        CHECK(st == 2 && strstr(log_, "twice.ini:5") && strstr(log_, "given twice"),
              "exit %d:\n%s", st, log_);
        CHECK(access(d, F_OK) != 0, "%s was made", d);
    }

    CHECK_CASE("a summary.json value of another type than its key's (\"fe_peak_um\": "
               "\"oops\") fails the case, naming the key; the value is copied nowhere")
    {
        char d[400], sj[500], t[2048];
        snprintf(d, sizeof d, "%s/tamper", base);
        int st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0,1,2", NULL);
        CHECK(st == 0 && count_results(d, 40) == 3, "exit %d:\n%s", st, log_);
        snprintf(sj, sizeof sj, "%s/cases/00000/summary.json", d);
        bool setup = json_patch(sj, "fe_peak_um", json_string("oops")) == 0;
        snprintf(sj, sizeof sj, "%s/cases/00001/summary.json", d);
        setup &= json_patch(sj, "killed", json_string("yes-injected")) == 0;
        snprintf(sj, sizeof sj, "%s/cases/00002/summary.json", d);
        setup &= json_patch(sj, "ticks", json_pack("[i]", 1)) == 0;
        CHECK(setup, "cannot tamper with the summaries in %s", d);
        if (!setup)
            break;
        st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0,1,2", NULL);
        CHECK(st == 1 && strstr(log_, "3 done before, 0 to run"), "exit %d:\n%s", st, log_);
        static const char *const want[3][2] = {
            {"fe_peak_um", "fe_peak_um is a string where summary.json has a number"},
            {"killed", "killed is a string where summary.json has true or false"},
            {"ticks", "ticks is a list where summary.json has a number"}};
        char v[300];
        for (int i = 0; i < 3; i++) {
            csv_get(d, i, "status", v, sizeof v);
            CHECK(!strcmp(v, "failed"), "case %d: %s", i, v);
            csv_get(d, i, "error", v, sizeof v);
            CHECK(strstr(v, want[i][1]), "case %d's error: %s", i, v);
            csv_get(d, i, want[i][0], v, sizeof v);
            CHECK(!v[0], "case %d's %s: '%s'", i, want[i][0], v);
        }
        static char text[1 << 20];
        for (int k = 0; k < 2; k++) {
            snprintf(p, sizeof p, "%s/%s", d, k ? "campaign.json" : "campaign.csv");
            proc_slurp(p, text, sizeof text);
            CHECK(text[0] && !strstr(text, "oops") && !strstr(text, "yes-injected"),
                  "%s holds the planted value", p);
        }
        /* a list is never a metric */
        struct hb_err e = {0};
        snprintf(t, sizeof t, "[campaign]\n%smetrics = fe_peak_um, moves\n", scen_line);
        CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:3") &&
                  strstr(e.msg, "'moves' is a list"),
              "%s", e.msg);
    }

    CHECK_CASE("result files are not followed when they are links (a summary.json, a "
               "result.json, a case directory), and no message quotes a file's text")
    {
        char d[400], f[600], v[300];
        snprintf(d, sizeof d, "%s/links", base);
        int st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0-3", NULL);
        CHECK(st == 0 && count_results(d, 40) == 4, "exit %d:\n%s", st, log_);
        bool setup = true;
        snprintf(f, sizeof f, "%s/cases/00000/summary.json", d);
        setup &= unlink(f) == 0 && symlink("/etc/passwd", f) == 0;
        snprintf(f, sizeof f, "%s/cases/00001/result.json", d);
        setup &= unlink(f) == 0 && symlink("/etc/passwd", f) == 0;
        /* our own file, holding what /etc/passwd holds */
        snprintf(f, sizeof f, "%s/cases/00002/summary.json", d);
        setup &= write_file(f, "root:x:0:0:root:/root:/bin/sh\n") == 0;
        CHECK(setup, "cannot plant the links in %s", d);
        if (!setup)
            break;
        st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0-3", NULL);
        CHECK(st == 1 && strstr(log_, "3 done before, 1 to run"), "exit %d:\n%s", st, log_);
        csv_get(d, 0, "status", v, sizeof v);
        CHECK(!strcmp(v, "failed"), "case 0: %s", v);
        csv_get(d, 0, "error", v, sizeof v);
        CHECK(strstr(v, "00000/summary.json: is a symbolic link: not followed"), "case 0: %s",
              v);
        /* the linked result.json: set aside (the link itself), the case run again */
        CHECK(strstr(log_, "00001/result.json: is a symbolic link") &&
                  strstr(log_, "not a result of case 1"),
              "%s", log_);
        csv_get(d, 1, "status", v, sizeof v);
        CHECK(!strcmp(v, "ok"), "case 1: %s", v);
        struct stat sb;
        snprintf(f, sizeof f, "%s/cases/00001/result-invalid.json", d);
        CHECK(lstat(f, &sb) == 0 && S_ISLNK(sb.st_mode), "%s is not the link set aside", f);
        snprintf(f, sizeof f, "%s/cases/00001/result.json", d);
        CHECK(lstat(f, &sb) == 0 && S_ISREG(sb.st_mode), "%s is not a new result", f);
        csv_get(d, 2, "error", v, sizeof v);
        CHECK(strstr(v, "00002/summary.json: not valid JSON (line 1, column"), "case 2: %s", v);
        csv_get(d, 3, "status", v, sizeof v);
        CHECK(!strcmp(v, "ok"), "case 3: %s", v);
        static char text[1 << 20];
        CHECK(!strstr(log_, "root") && !strstr(log_, "near"), "a file's text is quoted:\n%s",
              log_);
        for (int k = 0; k < 2; k++) {
            snprintf(f, sizeof f, "%s/%s", d, k ? "campaign.json" : "campaign.csv");
            proc_slurp(f, text, sizeof text);
            CHECK(text[0] && !strstr(text, "root") && !strstr(text, "near"),
                  "%s quotes a file's text", f);
        }
        /* a case directory that is a link: refused, nothing in it touched */
        char other[400], cd3[600], inside[700];
        snprintf(other, sizeof other, "%s/elsewhere", base);
        snprintf(cd3, sizeof cd3, "%s/cases/00003", d);
        snprintf(inside, sizeof inside, "%s/result.json", other);
        setup = rename(cd3, other) == 0 && symlink(other, cd3) == 0;
        CHECK(setup, "cannot make %s a link", cd3);
        if (!setup)
            break;
        struct stat before, after;
        stat(inside, &before);
        st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0-3", NULL);
        CHECK(st == 2 && strstr(log_, "cases/00003: is a symbolic link: not followed"),
              "exit %d:\n%s", st, log_);
        CHECK(stat(inside, &after) == 0 && after.st_ino == before.st_ino &&
                  after.st_mtim.tv_nsec == before.st_mtim.tv_nsec,
              "%s was touched", inside);
    }

    CHECK_CASE("a result.json that is not a whole result of its case (garbage, empty, a key "
               "missing or of another type, another case's, an unknown status) is set aside "
               "and the case runs again, with a message naming the file")
    {
        char d[400], f[600], v[300];
        snprintf(d, sizeof d, "%s/invalid", base);
        int st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0-6", NULL);
        CHECK(st == 0 && count_results(d, 40) == 7, "exit %d:\n%s", st, log_);
        bool setup = true;
        snprintf(f, sizeof f, "%s/cases/00000/result.json", d);
        setup &= write_file(f, "{{{ not json") == 0;
        snprintf(f, sizeof f, "%s/cases/00001/result.json", d);
        setup &= write_file(f, "") == 0;
        snprintf(f, sizeof f, "%s/cases/00002/result.json", d);
        setup &= json_patch(f, "status", json_null()) == 0;
        snprintf(f, sizeof f, "%s/cases/00003/result.json", d);
        setup &= json_patch(f, "attempts", json_string("two")) == 0;
        snprintf(f, sizeof f, "%s/cases/00004/result.json", d);
        setup &= json_patch(f, "case", json_integer(5)) == 0;
        snprintf(f, sizeof f, "%s/cases/00005/result.json", d);
        setup &= json_patch(f, "status", json_string("maybe")) == 0;
        CHECK(setup, "cannot damage the results in %s", d);
        if (!setup)
            break;
        st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0-6", NULL);
        CHECK(st == 0 && strstr(log_, "1 done before, 6 to run"), "exit %d:\n%s", st, log_);
        static const char *const why[6] = {"not valid JSON (line 1",
                                           "is empty (0 bytes)",
                                           "'status' is not a string",
                                           "'attempts' is not an integer",
                                           "another case's result (case 5)",
                                           "its status is neither ok nor failed"};
        for (int i = 0; i < 6; i++) {
            char want[600];
            snprintf(want, sizeof want, "%s/cases/%05d/result.json", d, i);
            const char *at = strstr(log_, want);
            char line[900] = "";
            if (at)
                snprintf(line, sizeof line, "%.*s", (int)strcspn(at, "\n"), at);
            char tail[64];
            snprintf(tail, sizeof tail, "not a result of case %d", i);
            CHECK(strstr(line, why[i]) && strstr(line, tail), "case %d: '%s'", i, line);
            csv_get(d, i, "status", v, sizeof v);
            CHECK(!strcmp(v, "ok"), "case %d: %s", i, v);
            snprintf(f, sizeof f, "%s/cases/%05d/attempts.log", d, i);
            CHECK(lines_of(f) == 2, "case %d ran %d times", i, lines_of(f));
            snprintf(f, sizeof f, "%s/cases/%05d/result-invalid.json", d, i);
            CHECK(access(f, F_OK) == 0, "%s is not kept", f);
        }
        CHECK(!strstr(log_, "maybe") && !strstr(log_, "two\""), "a file's text is quoted:\n%s",
              log_);
        snprintf(f, sizeof f, "%s/cases/00006/attempts.log", d);
        CHECK(lines_of(f) == 1, "the whole result of case 6 was run again");
    }

    CHECK_CASE("a campaign directory of another user's, or writable by every user, is refused; "
               "links planted in one of ours (campaign.lock, a case's logs, its files, the "
               "reports) are not written through")
    {
        char victim[400], d[400], f[700], text[64];
        snprintf(victim, sizeof victim, "%s/victim.txt", base);
        bool setup = write_file(victim, "victim\n") == 0;
        /* writable by all, and nobody's */
        for (int k = 0; k < 2; k++) {
            snprintf(d, sizeof d, "%s/%s", base, k ? "nobodys" : "open");
            setup &=
                mkdir(d, 0755) == 0 && (k ? chown(d, 65534, 65534) == 0 : chmod(d, 0777) == 0);
            int st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0", NULL);
            CHECK(st == 2 && strstr(log_, k ? "owned by uid 65534" : "with mode 0777") &&
                      strstr(log_, "not writable by every user"),
                  "exit %d:\n%s", st, log_);
            snprintf(f, sizeof f, "%s/plan.json", d);
            CHECK(access(f, F_OK) != 0, "%s was written", f);
        }
        /* ours, with a link at campaign.lock: refused, the target untouched */
        snprintf(d, sizeof d, "%s/planted", base);
        snprintf(f, sizeof f, "%s/campaign.lock", d);
        setup &= mkdir(d, 0755) == 0 && symlink(victim, f) == 0;
        CHECK(setup, "cannot set up %s", d);
        if (!setup)
            break;
        int st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0", NULL);
        CHECK(st == 2 && strstr(log_, "campaign.lock is a symbolic link: not followed"),
              "exit %d:\n%s", st, log_);
        /* links at a case's logs, files and temporary names, and at the reports' */
        unlink(f);
        static const char *const names[] = {"cases/00000/attempt-1.log",
                                            "cases/00000/attempts.log",
                                            "cases/00000/params.ini",
                                            "cases/00000/scenario.ini",
                                            "cases/00000/.summary.json.tmp",
                                            "cases/00000/.result.json.tmp",
                                            "matrix.dat",
                                            "matrix.md",
                                            "matrix.png",
                                            "histogram.png",
                                            "histogram.dat"};
        snprintf(f, sizeof f, "%s/cases", d);
        setup = mkdir(f, 0755) == 0;
        snprintf(f, sizeof f, "%s/cases/00000", d);
        setup &= mkdir(f, 0755) == 0;
        snprintf(f, sizeof f, "%s/cases/00000/.hil-run", d);
        setup &= write_file(f, "hilbench\n") == 0;
        for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
            snprintf(f, sizeof f, "%s/%s", d, names[k]);
            setup &= symlink(victim, f) == 0;
        }
        CHECK(setup, "cannot plant the links in %s", d);
        st = campaign(60, "tests/campaigns/t40.ini", "--out", d, "--cases", "0", NULL);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        proc_slurp(victim, text, sizeof text);
        CHECK(!strcmp(text, "victim\n"), "written through a link: %s", text);
        for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
            struct stat sb;
            snprintf(f, sizeof f, "%s/%s", d, names[k]);
            CHECK(lstat(f, &sb) != 0 || S_ISREG(sb.st_mode), "%s is still a link", names[k]);
        }
    }

    CHECK_CASE("a campaign's name is one path component: '../../x', 'a/b', '.x', '..', '', "
               "a control character are refused with file:line and key")
    {
        static const char *const bad[][2] = {{"../../../../tmp/x", "holds a '/'"},
                                             {"a/b", "holds a '/'"},
                                             {".hidden", "starts with a '.'"},
                                             {"..", "starts with a '.'"},
                                             {"", "is empty"},
                                             {"x\x01y", "(byte 0x01)"}};
        for (int k = 0; k < 6; k++) {
            struct hb_err e = {0};
            char t[2048];
            snprintf(t, sizeof t, "[campaign]\n%smetrics = fe_peak_um\nname = %s\n", scen_line,
                     bad[k][0]);
            CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:4: [campaign] name") &&
                      strstr(e.msg, bad[k][1]),
                  "name = '%s': %s", bad[k][0], e.msg);
        }
        /* and the file's own name when no name is given */
        struct hb_err e = {0};
        char t[2048];
        snprintf(p, sizeof p, "%s/.ini", base);
        snprintf(t, sizeof t, "[campaign]\n%smetrics = fe_peak_um\n", scen_line);
        write_file(p, t);
        struct campaign c;
        int rc = campaign_load(&c, p, &e);
        if (rc == 0)
            campaign_free(&c);
        CHECK(rc < 0 && strstr(e.msg, "is empty") && strstr(e.msg, "set [campaign] name"), "%s",
              e.msg);
    }

    CHECK_CASE("hil campaign with name = ../../../../escaped and no --out creates nothing "
               "outside runs/")
    {
        char box[400], esc[400], runs[500], t[2048], ini[400];
        snprintf(box, sizeof box, "%s/namebox", base);
        snprintf(esc, sizeof esc, "%s/escaped", base);
        snprintf(runs, sizeof runs, "%s/runs", box);
        snprintf(ini, sizeof ini, "%s/escape.ini", base);
        /* from box/, runs/campaign-../../../../escaped is base/escaped */
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\nengine = inproc\nname = "
                 "../../../../escaped\n[set]\nbench.duration_s = 0.5\n"
                 "plant.params = %s/params/paper.ini\n[grid]\ncontroller.loop = semi, full\n",
                 scen_line, cwd);
        bool setup = mkdir(box, 0755) == 0 && write_file(ini, t) == 0 && chdir(box) == 0;
        CHECK(setup, "cannot set up %s", box);
        if (!setup)
            break;
        int st = campaign(60, ini, NULL);
        CHECK(st == 2 && strstr(log_, "escape.ini:5: [campaign] name") &&
                  strstr(log_, "one path component"),
              "exit %d:\n%s", st, log_);
        CHECK(access(esc, F_OK) != 0 && access(runs, F_OK) != 0, "%s or %s was made", esc,
              runs);
        /* the same file with a name of one component runs, inside runs/ */
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\nengine = inproc\nname = fine one\n"
                 "[set]\nbench.duration_s = 0.5\nplant.params = %s/params/paper.ini\n"
                 "[grid]\ncontroller.loop = semi, full\n",
                 scen_line, cwd);
        write_file(ini, t);
        st = campaign(60, ini, NULL);
        snprintf(p, sizeof p, "%s/campaign-fine one/campaign.csv", runs);
        CHECK(st == 0 && access(p, F_OK) == 0, "exit %d, %s:\n%s", st, p, log_);
        CHECK(chdir(cwd) == 0, "cannot go back to %s", cwd);
    }

    CHECK_CASE("a case without motion in its window is failed with 'no motion' (not ok with "
               "empty metrics) and not retried; a grid whose motion starts after the run ends "
               "is refused before anything runs")
    {
        char scen[400], ini[400], d[400], t[2048], v[300];
        snprintf(scen, sizeof scen, "%s/still.ini", base);
        snprintf(ini, sizeof ini, "%s/still-campaign.ini", base);
        snprintf(d, sizeof d, "%s/still", base);
        /* no profile: the window opens at [motion] start_s (0.1 s by default), after the
         * first case's end */
        snprintf(t, sizeof t,
                 "[bench]\nduration_s = 0.5\n[plant]\nparams = %s/params/paper.ini\n", cwd);
        bool setup = write_file(scen, t) == 0;
        snprintf(t, sizeof t,
                 "[campaign]\nscenario = %s\nmetrics = fe_peak_um, ticks\nengine = inproc\n"
                 "[grid]\nbench.duration_s = 0.05, 0.3\n",
                 scen);
        setup &= write_file(ini, t) == 0;
        CHECK(setup, "cannot write %s", ini);
        if (!setup)
            break;
        int st = campaign(60, ini, "--out", d, NULL);
        CHECK(st == 1 && strstr(log_, "case 0 failed") && strstr(log_, "no motion"),
              "exit %d:\n%s", st, log_);
        csv_get(d, 0, "status", v, sizeof v);
        CHECK(!strcmp(v, "failed"), "case 0: %s", v);
        csv_get(d, 0, "attempts", v, sizeof v);
        CHECK(!strcmp(v, "1"), "case 0 ran %s times", v);
        csv_get(d, 0, "error", v, sizeof v);
        CHECK(strstr(v, "no motion") && strstr(v, "fe_peak_um is null"), "error column: %s", v);
        csv_get(d, 0, "fe_peak_um", v, sizeof v);
        CHECK(!v[0], "case 0's fe_peak_um: '%s'", v);
        csv_get(d, 1, "status", v, sizeof v);
        CHECK(!strcmp(v, "ok"), "case 1: %s", v);
        csv_get(d, 1, "fe_peak_um", v, sizeof v);
        char *end;
        strtod(v, &end);
        CHECK(v[0] && !*end, "case 1's fe_peak_um: '%s'", v);
        snprintf(p, sizeof p, "%s/campaign.csv", d);
        static char text[1 << 16];
        proc_slurp(p, text, sizeof text);
        CHECK(text[0] && !strstr(text, "nan"), "campaign.csv:\n%s", text);
        snprintf(p, sizeof p, "%s/campaign.json", d);
        json_error_t je;
        json_t *cj = json_load_file(p, 0, &je);
        json_t *c0 = cj ? json_array_get(json_object_get(cj, "cases"), 0) : NULL;
        CHECK(c0 && !strcmp(json_string_value(json_object_get(c0, "status")) ?: "", "failed") &&
                  json_is_null(json_object_get(json_object_get(c0, "metrics"), "fe_peak_um")),
              "campaign.json's case 0: %s", cj ? "not failed with null" : je.text);
        json_decref(cj);
        /* run again: it stays reported, and is not run */
        st = campaign(60, ini, "--out", d, NULL);
        CHECK(st == 1 && strstr(log_, "2 done before, 0 to run"), "exit %d:\n%s", st, log_);
        /* a grid point whose motion starts after its run: refused, nothing made */
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\nengine = inproc\n[grid]\n"
                 "motion.start_s = 0.1, 8\n",
                 scen_line);
        snprintf(ini, sizeof ini, "%s/late.ini", base);
        snprintf(d, sizeof d, "%s/late", base);
        write_file(ini, t);
        st = campaign(60, ini, "--out", d, NULL);
        CHECK(st == 2 && strstr(log_, "case 1 (motion.start_s=8)") &&
                  strstr(log_, "[motion] start_s = '8'") &&
                  strstr(log_, "[bench] duration_s = 7.5 ("),
              "exit %d:\n%s", st, log_);
        CHECK(access(d, F_OK) != 0, "%s was made", d);
    }

    CHECK_CASE("inproc refuses what the in-process loop does not model")
    {
        struct hb_err e;
        char t[2048];
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\n[set]\niod.driver = socketcan\n"
                 "controller.driver = socketcan\n",
                 scen_line);
        snprintf(p, sizeof p, "%s/can.ini", base);
        write_file(p, t);
        struct campaign c;
        int rc = campaign_load(&c, p, &e);
        CHECK(rc == 0, "%s", e.msg);
        if (rc == 0) {
            CHECK(campaign_check(&c, CAMPAIGN_INPROC, &e) < 0 &&
                      strstr(e.msg, "--engine bench"),
                  "%s", e.msg);
            CHECK(campaign_check(&c, CAMPAIGN_BENCH, &e) == 0, "bench takes it: %s", e.msg);
            campaign_free(&c);
        }
    }

    /* The inproc reference of the 40-case campaign. */
    char ref[300], j1[300];
    snprintf(ref, sizeof ref, "%s/t40-jobs2", base);
    snprintf(j1, sizeof j1, "%s/t40-jobs1", base);
    CHECK_CASE("a [curve] report plots a metric against a numeric axis, a curve per value of "
               "the series axis, from the values campaign.csv holds; a non-numeric x, an "
               "unknown key refused at their lines")
    {
        char t[2048], dir[400];
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\nengine = inproc\n[grid]\n"
                 "controller.kp = 90, 50, 70\ncontroller.loop = semi, full\n"
                 "[curve]\nx = controller.kp\nseries = controller.loop\nmetric = fe_peak_um\n",
                 scen_line);
        snprintf(p, sizeof p, "%s/curve.ini", base);
        write_file(p, t);
        snprintf(dir, sizeof dir, "%s/curve", base);
        int st = campaign(120, p, "--out", dir, NULL);
        CHECK(st == 0 && strstr(log_, "fe_peak_um against controller.kp"), "exit %d:\n%s", st,
              log_);
        char lines[8][4096], path[500];
        snprintf(path, sizeof path, "%s/curve.dat", dir);
        int n = read_lines(path, lines, 8);
        CHECK(n == 4, "%d lines in curve.dat", n);
        /* x in increasing order, semi then full: case k is kp[k / 2], loop k % 2 */
        static const char *const kp[3] = {"90", "50", "70"};
        static const int row_of_kp[3] = {3, 1, 2};
        for (int k = 0; k < 6 && n == 4; k++) {
            char v[64];
            csv_get(dir, k, "fe_peak_um", v, sizeof v);
            char *q = lines[row_of_kp[k / 2]], *end;
            double x = strtod(q, &end), col[2];
            col[0] = strtod(end, &end);
            col[1] = strtod(end, &end);
            CHECK(x == atof(kp[k / 2]) && fabs(col[k % 2] - atof(v)) <= 1e-6 * fabs(atof(v)),
                  "case %d: curve.dat '%s', campaign.csv %s", k, lines[row_of_kp[k / 2]], v);
        }
        snprintf(path, sizeof path, "%s/curve.png", dir);
        struct stat sb;
        CHECK(stat(path, &sb) == 0 && sb.st_size > 1000, "%s", path);
        struct hb_err e;
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\n[grid]\ncontroller.loop = semi, full\n"
                 "[curve]\nx = controller.loop\nmetric = fe_peak_um\n",
                 scen_line);
        CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:7") && strstr(e.msg, "numeric"),
              "%s", e.msg);
        snprintf(t, sizeof t,
                 "[campaign]\n%smetrics = fe_peak_um\n[grid]\ncontroller.kp = 1, 2\n"
                 "[curve]\nx = controller.kp\nmetric = fe_peak_um\ncolour = red\n",
                 scen_line);
        CHECK(load_text(t, &e) < 0 && strstr(e.msg, "bad.ini:9") && strstr(e.msg, "unknown key"),
              "%s", e.msg);
    }

    CHECK_CASE("a 40-case campaign gives the same campaign.csv with --jobs 1 and --jobs 2")
    {
        int st = campaign(120, "tests/campaigns/t40.ini", "--out", ref, "--jobs", "2", NULL);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        st = campaign(120, "tests/campaigns/t40.ini", "--out", j1, "--jobs", "1", NULL);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        csv_metrics(ref, csv1, sizeof csv1, false);
        csv_metrics(j1, csv2, sizeof csv2, false);
        CHECK(csv1[0] && !strcmp(csv1, csv2), "campaign.csv differs:\n%.2000s\n---\n%.2000s",
              csv1, csv2);
        char v[64];
        csv_get(ref, 0, "killed", v, sizeof v);
        CHECK(!strcmp(v, "true"), "case 0 (collision) killed: %s", v);
        csv_get(ref, 39, "engine", v, sizeof v);
        CHECK(!strcmp(v, "inproc"), "the engine is recorded: %s", v);
        CHECK(strstr(log_, "fault matrix") && strstr(log_, "yield:"), "reports:\n%s", log_);
        snprintf(p, sizeof p, "%s/matrix.png", ref);
        struct stat sb;
        CHECK(stat(p, &sb) == 0 && sb.st_size > 1000, "%s", p);
        snprintf(p, sizeof p, "%s/histogram.png", ref);
        CHECK(stat(p, &sb) == 0 && sb.st_size > 1000, "%s", p);
        snprintf(p, sizeof p, "%s/cases/00000/summary.json", ref);
        CHECK(keys_known(p, why, sizeof why) == 0, "%s", why);
    }

    CHECK_CASE("run again, a finished campaign runs nothing and writes the same results")
    {
        struct stamp before[40];
        stamps(ref, 40, before);
        int st = campaign(60, "tests/campaigns/t40.ini", "--out", ref, NULL);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        CHECK(strstr(log_, "40 done before, 0 to run"), "%s", log_);
        CHECK(repeated(ref, 40, before, why, sizeof why) == 0, "%s", why);
        csv_metrics(ref, csv2, sizeof csv2, false);
        CHECK(!strcmp(csv1, csv2), "campaign.csv changed");
    }

    CHECK_CASE("a directory of another campaign is refused, not mixed")
    {
        int st = campaign(60, "scenarios/campaigns/fig10-map.ini", "--out", ref, NULL);
        CHECK(st == 2 && strstr(log_, "another --out"), "exit %d:\n%s", st, log_);
    }

    /* The Slurm job script, read through the stand-ins of fake_slurm. */
    char fake[300], fakepath[4096], oldpath[4000];
    snprintf(fake, sizeof fake, "%s/fakebin", base);
    snprintf(oldpath, sizeof oldpath, "%s", getenv("PATH") ? getenv("PATH") : "/usr/bin:/bin");
    snprintf(fakepath, sizeof fakepath, "%s:%.3500s", fake, oldpath);
    bool faked = fake_slurm(fake) == 0;
    CHECK_CASE("--slurm: a control character in --out is refused before anything is made "
               "(in the job script a newline would end a comment's line and make the rest of "
               "it a command)")
    {
        CHECK(faked, "cannot write the stand-ins in %s", fake);
        if (!faked)
            break;
        setenv("PATH", fakepath, 1);
        static const char *const bad[][2] = {{"\ntouch %s #", "a newline (byte 0x0a)"},
                                             {"\ttab", "a tab (byte 0x09)"},
                                             {"\x1b[2J", "(byte 0x1b)"},
                                             {"\x7f", "(byte 0x7f)"}};
        char pwned[400], victim[400], hostile[900], tail[500];
        snprintf(pwned, sizeof pwned, "%s/pwned", base);
        snprintf(victim, sizeof victim, "%s/d", base);
        for (int k = 0; k < 4; k++) {
            snprintf(tail, sizeof tail, bad[k][0], pwned);
            snprintf(hostile, sizeof hostile, "%s%s", victim, tail);
            /* --slurm first: where it is not refused, the stand-in runs the script */
            for (int v = 0; v < 2; v++) {
                int st = campaign(60, "tests/campaigns/t40.ini", "--out", hostile, "--cases",
                                  "0", v == 0 ? "--slurm" : "--quiet", NULL);
                CHECK(st == 2 && strstr(log_, "hil campaign: --out \"") &&
                          strstr(log_, bad[k][1]) && strstr(log_, "control characters"),
                      "%s: exit %d:\n%s", bad[k][1], st, log_);
                /* the message shows the byte escaped: it cannot forge a line itself */
                CHECK(!strpbrk(strstr(log_, "--out") ? strstr(log_, "--out") : log_,
                               "\t\x1b\x7f") &&
                          !strstr(log_, "\ntouch"),
                      "the message holds the raw byte:\n%s", log_);
            }
            CHECK(access(hostile, F_OK) != 0 && access(victim, F_OK) != 0,
                  "%s: a directory was made", bad[k][1]);
        }
        char args[400];
        snprintf(args, sizeof args, "%s/sbatch.args", fake);
        CHECK(access(args, F_OK) != 0, "sbatch was run");
        CHECK(access(pwned, F_OK) != 0, "the script's command ran: %s exists", pwned);
        setenv("PATH", oldpath, 1);
    }

    /* A directory with blanks, both quotes, $(...), backquotes, a ; and %: legitimate,
     * and every one of them would break an unquoted word or sbatch's pattern. */
    char odd[700], odd_real[PATH_MAX];
    snprintf(odd, sizeof odd, "%s/it's a \"q\" dir; $(touch pwned1) `touch pwned2` 100%%j %%A",
             base);
    CHECK_CASE("--slurm: a path with blanks, quotes, $(...), backquotes and %% is one word of "
               "the job script, as sh parses it, and sbatch's --output gets %%%% for %%")
    {
        if (!faked)
            break;
        setenv("PATH", fakepath, 1);
        int st = campaign(60, "tests/campaigns/t40.ini", "--slurm", "--tasks", "2", "--out",
                          odd, "--cases", "0,1", NULL);
        setenv("PATH", oldpath, 1);
        /* the stand-in ran nothing: the two cases stay to do */
        CHECK(st == 1 && strstr(log_, "submitted Slurm job 4242") && strstr(log_, "not run"),
              "exit %d:\n%s", st, log_);
        if (!realpath(odd, odd_real)) {
            CHECK(0, "%s was not made", odd);
            break;
        }
        static char l[16][4096];
        char sp[PATH_MAX + 64];
        snprintf(sp, sizeof sp, "%s/slurm/job-1.sh", odd_real);
        int n = read_lines(sp, l, 16);
        CHECK(n >= 5 && !strcmp(l[0], "#!/bin/sh"), "%s: %d lines", sp, n);
        /* sbatch reads #SBATCH up to the first command: one command, the exec, last */
        int cmds = 0, array_at = -1, exec_at = -1;
        for (int i = 1; i < n; i++) {
            if (!strcmp(l[i], "#SBATCH --array=0-1"))
                array_at = i;
            if (l[i][0] && l[i][0] != '#') {
                cmds++;
                if (!strncmp(l[i], "exec ", 5))
                    exec_at = i;
            }
        }
        CHECK(cmds == 1 && exec_at == n - 1 && array_at > 0 && array_at < exec_at,
              "%d command lines, --array at line %d, exec at %d of %d", cmds, array_at + 1,
              exec_at + 1, n);
        char cmd[1200], so[1024];
        snprintf(cmd, sizeof cmd, "sh -n \"$0\"");
        st = proc_run((char *[]){"/bin/sh", "-c", cmd, sp, NULL}, so, sizeof so, 10);
        CHECK(st == 0, "sh -n %s: exit %d: %s", sp, st, so);
        /* the words sh made of the exec line */
        snprintf(p, sizeof p, "%s/words.txt", fake);
        n = read_lines(p, l, 16);
        char exe[PATH_MAX], todo[PATH_MAX + 64];
        snprintf(todo, sizeof todo, "%s/slurm/todo-1.txt", odd_real);
        CHECK(realpath(hil, exe) && n == 16 && !strcmp(l[0], exe) &&
                  !strcmp(l[1], "campaign") && !strcmp(l[2], "--worker") &&
                  !strcmp(l[3], odd_real) && !strcmp(l[4], "--todo") && !strcmp(l[5], todo) &&
                  !strcmp(l[7], "0") && !strcmp(l[9], "2"),
              "%d words: [0] %s [3] %s [5] %s", n, n > 0 ? l[0] : "", n > 3 ? l[3] : "",
              n > 5 ? l[5] : "");
        snprintf(p, sizeof p, "%s/sandbox/pwned1", fake);
        snprintf(a, sizeof a, "%s/sandbox/pwned2", fake);
        CHECK(access(p, F_OK) != 0 && access(a, F_OK) != 0 && access("pwned1", F_OK) != 0 &&
                  access("pwned2", F_OK) != 0,
              "a command substitution of the path ran");
        /* --output: every % of the path doubled, Slurm's own %A_%a after it */
        char want[2 * PATH_MAX], *w = want;
        w += sprintf(w, "--output=");
        for (const char *c = odd_real; *c; c++) {
            if (*c == '%')
                *w++ = '%';
            *w++ = *c;
        }
        sprintf(w, "/slurm/task-%%A_%%a.out");
        snprintf(p, sizeof p, "%s/sbatch.args", fake);
        n = read_lines(p, l, 16);
        bool found = false;
        for (int i = 0; i < n; i++)
            found |= !strcmp(l[i], want);
        CHECK(found, "sbatch was not given %s", want);
    }

    CHECK_CASE("--slurm: a backslash in --out is refused (Slurm would expand no %%A_%%a)")
    {
        char bs[400];
        snprintf(bs, sizeof bs, "%s/back\\slash", base);
        int st = campaign(60, "tests/campaigns/t40.ini", "--slurm", "--out", bs, NULL);
        CHECK(st == 2 && strstr(log_, "backslash") && strstr(log_, "--out"), "exit %d:\n%s", st,
              log_);
        CHECK(access(bs, F_OK) != 0, "%s was made", bs);
    }

    /* The bench engine on a sample: killed with SIGKILL halfway, run again. */
    static const char *const local_sample = "0,5,10,15,16,20,25,30";
    static const int local_cases[] = {0, 5, 10, 15, 16, 20, 25, 30};
    char kd[300];
    snprintf(kd, sizeof kd, "%s/t40-bench-killed", base);
    CHECK_CASE(
        "bench engine: a campaign killed halfway and run again loses no finished case and "
        "repeats none")
    {
        char out[400];
        snprintf(out, sizeof out, "%s/killed.log", base);
        char *argv[] = {hil,
                        "campaign",
                        "tests/campaigns/t40.ini",
                        "--out",
                        kd,
                        "--engine",
                        "bench",
                        "--jobs",
                        "2",
                        "--cases",
                        (char *)local_sample,
                        NULL};
        pid_t pid = proc_start(argv, out);
        int done = 0;
        for (int t = 0; t < 1200 && done < 3; t++) {
            usleep(50000);
            done = count_results(kd, 40);
        }
        CHECK(done >= 3 && done < 8, "%d of 8 done when killed", done);
        /* campaign.json shows the progress while it runs */
        snprintf(p, sizeof p, "%s/campaign.json", kd);
        json_error_t je;
        json_t *cj = json_load_file(p, 0, &je);
        const char *state =
            cj ? json_string_value(json_object_get(json_object_get(cj, "progress"), "state"))
               : NULL;
        CHECK(state && !strcmp(state, "running"), "campaign.json progress: %s",
              state ? state : je.text);
        json_decref(cj);
        kill(pid, SIGKILL);
        proc_wait(pid, 10);
        struct stamp before[40];
        stamps(kd, 40, before);
        int st = campaign(300, "tests/campaigns/t40.ini", "--out", kd, "--engine", "bench",
                          "--jobs", "2", "--cases", local_sample, NULL);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        CHECK(count_results(kd, 40) == 8, "%d of 8 done", count_results(kd, 40));
        CHECK(repeated(kd, 40, before, why, sizeof why) == 0, "%s", why);
        int ndone = 0;
        for (int i = 0; i < 40; i++)
            ndone += before[i].done;
        char want[64];
        snprintf(want, sizeof want, "%d done before, %d to run", ndone, 8 - ndone);
        CHECK(strstr(log_, want), "'%s' in:\n%s", want, log_);
        CHECK(lock_free(kd), "a process of the campaign is still running");
        proc_slurp(out, log_, sizeof log_);
        CHECK(strstr(log_, "done") && strstr(log_, "running"), "progress lines:\n%s", log_);
    }

    CHECK_CASE("engines: the bench and inproc give the same summary.json on a sample of cases")
    {
        int n = 0;
        for (size_t k = 0; k < sizeof local_cases / sizeof local_cases[0]; k++) {
            snprintf(a, sizeof a, "%s/cases/%05d/summary.json", ref, local_cases[k]);
            snprintf(b, sizeof b, "%s/cases/%05d/summary.json", kd, local_cases[k]);
            if (same_summary(a, b, why, sizeof why)) {
                CHECK(0, "case %d: %s", local_cases[k], why);
                break;
            }
            if (keys_known(b, why, sizeof why)) {
                CHECK(0, "%s", why);
                break;
            }
            char v[64];
            csv_get(kd, local_cases[k], "engine", v, sizeof v);
            CHECK(!strcmp(v, "bench"), "case %d engine %s", local_cases[k], v);
            n++;
        }
        CHECK(n == 8, "%d cases compared", n);
    }

    CHECK_CASE("a failing case is retried once, then reported with its log; the others run")
    {
        char fd[300];
        snprintf(fd, sizeof fd, "%s/fail", base);
        int st = campaign(120, "tests/campaigns/fail.ini", "--out", fd, "--jobs", "2", NULL);
        CHECK(st == 1, "exit %d:\n%s", st, log_);
        char v[300];
        csv_get(fd, 0, "status", v, sizeof v);
        CHECK(!strcmp(v, "ok"), "case 0: %s", v);
        csv_get(fd, 1, "status", v, sizeof v);
        CHECK(!strcmp(v, "failed"), "case 1: %s", v);
        csv_get(fd, 1, "attempts", v, sizeof v);
        CHECK(!strcmp(v, "2"), "case 1 attempts %s", v);
        csv_get(fd, 1, "log", v, sizeof v);
        snprintf(p, sizeof p, "%s/%s", fd, v);
        static char lg[65536];
        proc_slurp(p, lg, sizeof lg);
        /* the daemons' own words, whether hil run found them dead at start-up or gave up
         * restarting them */
        CHECK(strstr(lg, "socketcan") && strstr(lg, "hil: "), "log %s:\n%s", p, lg);
        csv_get(fd, 1, "error", v, sizeof v);
        CHECK(strstr(v, "socketcan"), "error column: %s", v);
        CHECK(strstr(log_, "case 1 failed") && strstr(log_, "attempt-2.log"), "%s", log_);
        snprintf(p, sizeof p, "%s/cases/00001/attempts.log", fd);
        CHECK(lines_of(p) == 2, "%d attempts logged", lines_of(p));
        /* run again: the failure stays reported and is not retried, unless asked */
        st = campaign(120, "tests/campaigns/fail.ini", "--out", fd, NULL);
        CHECK(st == 1 && strstr(log_, "2 done before, 0 to run") && lines_of(p) == 2,
              "exit %d, %d attempts:\n%s", st, lines_of(p), log_);
        st = campaign(120, "tests/campaigns/fail.ini", "--out", fd, "--retry-failed", NULL);
        CHECK(st == 1 && strstr(log_, "1 done before, 1 to run") && lines_of(p) == 4,
              "--retry-failed: exit %d, %d attempts:\n%s", st, lines_of(p), log_);
        snprintf(p, sizeof p, "%s/cases/00001/result-failed.json", fd);
        CHECK(access(p, F_OK) == 0, "the earlier failure is kept: %s", p);
    }

    /* Slurm: a one-node cluster under the build directory. */
    char cluster[400], slurm_conf[500];
    snprintf(cluster, sizeof cluster, "%s/slurm-test-%d", proc_build(), (int)getpid());
    bool up = false;
    CHECK_CASE("a one-node Slurm starts (munged, slurmctld, slurmd under %s)", proc_build())
    {
        char *argv[] = {"/bin/sh", "tests/slurm/cluster.sh", "start", cluster, NULL};
        int st = proc_run(argv, log_, sizeof log_, 90);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        char *l = strstr(log_, "SLURM_CONF=");
        if (st == 0 && l) {
            snprintf(slurm_conf, sizeof slurm_conf, "%s", l + strlen("SLURM_CONF="));
            slurm_conf[strcspn(slurm_conf, "\n")] = 0;
            setenv("SLURM_CONF", slurm_conf, 1);
            up = true;
        }
    }
    if (up) {
        char sd[300];
        snprintf(sd, sizeof sd, "%s/t40-slurm", base);
        CHECK_CASE("the 40-case campaign through --slurm gives the campaign.csv of --jobs 2")
        {
            int st = campaign(300, "tests/campaigns/t40.ini", "--out", sd, "--slurm", "--tasks",
                              "4", NULL);
            CHECK(st == 0, "exit %d:\n%s", st, log_);
            CHECK(strstr(log_, "submitted Slurm job"), "%s", log_);
            csv_metrics(sd, csv2, sizeof csv2, false);
            CHECK(csv2[0] && !strcmp(csv1, csv2),
                  "campaign.csv differs:\n%.2000s\n---\n%.2000s", csv1, csv2);
            int tasks = 0;
            snprintf(p, sizeof p, "%s/slurm", sd);
            DIR *d = opendir(p);
            for (struct dirent *de; d && (de = readdir(d));)
                tasks += !strncmp(de->d_name, "task-", 5);
            if (d)
                closedir(d);
            CHECK(tasks == 4, "%d array task outputs", tasks);
        }

        static const char *const slurm_sample = "2,7,12,13,35,37";
        static const int slurm_cases[] = {2, 7, 12, 13, 35, 37};
        char cd[300];
        snprintf(cd, sizeof cd, "%s/t40-slurm-cancelled", base);
        CHECK_CASE("bench engine on Slurm: a cancelled job continues when run again, repeating "
                   "no finished case")
        {
            char out[400];
            snprintf(out, sizeof out, "%s/cancelled.log", base);
            char *argv[] = {hil,     "campaign", "tests/campaigns/t40.ini",
                            "--out", cd,         "--engine",
                            "bench", "--slurm",  "--tasks",
                            "2",     "--cases",  (char *)slurm_sample,
                            NULL};
            pid_t pid = proc_start(argv, out);
            int done = 0;
            for (int t = 0; t < 2400 && done < 2; t++) {
                usleep(50000);
                done = count_results(cd, 40);
            }
            char job[64] = "";
            campaign_slurm_job(cd, job, sizeof job);
            CHECK(done >= 2 && job[0], "%d done, job '%s'", done, job);
            char scmd[128], scl[1024];
            snprintf(scmd, sizeof scmd, "scancel %s", job); /* our own job only */
            char *sc[] = {"/bin/sh", "-c", scmd, NULL};
            int st = job[0] ? proc_run(sc, scl, sizeof scl, 30) : -1;
            CHECK(st == 0, "scancel %s: exit %d %s", job, st, scl);
            st = proc_wait(pid, 120);
            proc_slurp(out, log_, sizeof log_);
            struct stamp before[40];
            stamps(cd, 40, before);
            int ndone = 0;
            for (int i = 0; i < 40; i++)
                ndone += before[i].done;
            CHECK(ndone < 6 ? st == 1 && strstr(log_, "not run") : st == 0,
                  "exit %d with %d of 6 done:\n%s", st, ndone, log_);
            st = campaign(300, "tests/campaigns/t40.ini", "--out", cd, "--engine", "bench",
                          "--slurm", "--tasks", "2", "--cases", slurm_sample, NULL);
            CHECK(st == 0, "exit %d:\n%s", st, log_);
            CHECK(count_results(cd, 40) == 6, "%d of 6 done", count_results(cd, 40));
            CHECK(repeated(cd, 40, before, why, sizeof why) == 0, "%s", why);
            for (size_t k = 0; k < sizeof slurm_cases / sizeof slurm_cases[0]; k++) {
                snprintf(a, sizeof a, "%s/cases/%05d/summary.json", ref, slurm_cases[k]);
                snprintf(b, sizeof b, "%s/cases/%05d/summary.json", cd, slurm_cases[k]);
                if (same_summary(a, b, why, sizeof why)) {
                    CHECK(0, "bench on Slurm vs inproc, case %d: %s", slurm_cases[k], why);
                    break;
                }
            }
        }
        CHECK_CASE("--slurm through Slurm itself: the path with blanks, quotes, $(...) and %% "
                   "runs its cases, each task writes its own output")
        {
            char od[800];
            snprintf(od, sizeof od, "%s real", odd);
            int st = campaign(300, "tests/campaigns/t40.ini", "--out", od, "--slurm", "--tasks",
                              "2", "--cases", "0,1", NULL);
            CHECK(st == 0 && count_results(od, 40) == 2, "exit %d, %d of 2 done:\n%s", st,
                  count_results(od, 40), log_);
            char job[64] = "";
            campaign_slurm_job(od, job, sizeof job);
            for (int t = 0; t < 2; t++) {
                char to[1000];
                snprintf(to, sizeof to, "%s/slurm/task-%s_%d.out", od, job, t);
                CHECK(job[0] && access(to, F_OK) == 0, "no %s", to);
            }
            CHECK(access("pwned1", F_OK) != 0 && access("pwned2", F_OK) != 0,
                  "a command substitution of the path ran");
        }

        char *argv[] = {"/bin/sh", "tests/slurm/cluster.sh", "stop", cluster, NULL};
        CHECK_CASE("the one-node Slurm stops")
        {
            int st = proc_run(argv, log_, sizeof log_, 60);
            CHECK(st == 0, "exit %d:\n%s", st, log_);
        }
    }
    int rc = check_done();
    if (rc == 0) {
        char cmd[800];
        snprintf(cmd, sizeof cmd, "rm -rf %s %s", base, cluster);
        if (system(cmd) != 0)
            fprintf(stderr, "could not remove %s\n", base);
    }
    return rc;
}
