/* Several axes on one bench (docs/architecture.md, "Axes"), end to end with hil run:
 *   - one-axis scenarios write logs byte for byte as the bench did before it had axes:
 *     sha256 (coreutils' sha256sum) of run.lcm against the figures recorded from the
 *     commit before axes came in (f58b44e), scenario by scenario;
 *   - a circle on two axes: one plantd per axis, each axis's data on channels of its
 *     own, read back with LCM's own log reader; the references ctrld hands the axes lie
 *     on the commanded circle (motion/path.h's geometry, checked here from the logged
 *     numbers alone);
 *   - kill -9 of the Y axis's plantd mid-run changes no message of any channel;
 *   - a fault names its axis and acts on that axis alone;
 *   - bad input naming an axis the scenario lacks, a path leaving an axis's stroke, a
 *     path on one axis: refused before anything starts, naming file, line and axis. */
#include <errno.h>
#include <lcm/eventlog.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "loop/loop.h"
#include "msg/msg.h"
#include "scenario/scenario.h"
#include "tests/check.h"
#include "harness/json.h"
#include "tests/msgcmp.h"
#include "harness/proc.h"

static char inst[64], base[160];
static char log_[1 << 16];

static const char *dir(const char *name)
{
    static char b[4][300];
    static int i;
    char *p = b[i++ % 4];
    snprintf(p, 300, "%s/%s", base, name);
    return p;
}

static const char *file_in(const char *d, const char *f)
{
    static char b[4][400];
    static int i;
    char *p = b[i++ % 4];
    snprintf(p, 400, "%s/%s", d, f);
    return p;
}

/* sha256sum's digest of path, or "" */
static void sha256(const char *path, char out[65])
{
    char cmd[600];
    snprintf(cmd, sizeof cmd, "sha256sum '%s'", path);
    out[0] = 0;
    FILE *p = popen(cmd, "r");
    if (!p)
        return;
    if (fscanf(p, "%64s", out) != 1)
        out[0] = 0;
    pclose(p);
}

/* Every event of a log with LCM's reader: per channel, the raw data bytes in order. */
#define MAX_CH 24
struct chan {
    char name[32];
    size_t n, bytes, cap;
    unsigned char *data; /* the events' data, each prefixed by its 4-byte length */
};
struct rec {
    struct chan ch[MAX_CH];
    int nch;
};

static struct chan *chan_of(struct rec *r, const char *name)
{
    for (int i = 0; i < r->nch; i++)
        if (!strcmp(r->ch[i].name, name))
            return &r->ch[i];
    if (r->nch == MAX_CH)
        return NULL;
    struct chan *c = &r->ch[r->nch++];
    snprintf(c->name, sizeof c->name, "%s", name);
    return c;
}

static int read_rec(const char *path, struct rec *r)
{
    memset(r, 0, sizeof *r);
    lcm_eventlog_t *l = lcm_eventlog_create(path, "r");
    if (!l)
        return -1;
    lcm_eventlog_event_t *ev;
    while ((ev = lcm_eventlog_read_next_event(l))) {
        struct chan *c = chan_of(r, ev->channel);
        if (c) {
            if (c->bytes + ev->datalen + 4 > c->cap) {
                c->cap = (c->cap + ev->datalen + 4) * 2;
                c->data = realloc(c->data, c->cap);
            }
            uint32_t len = (uint32_t)ev->datalen;
            memcpy(c->data + c->bytes, &len, 4);
            memcpy(c->data + c->bytes + 4, ev->data, ev->datalen);
            c->bytes += 4 + ev->datalen;
            c->n++;
        }
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(l);
    return 0;
}

static void free_rec(struct rec *r)
{
    for (int i = 0; i < r->nch; i++)
        free(r->ch[i].data);
}

/* The messages of channel name, decoded as type kind into a new array. */
static void *decode_all(const struct rec *r, const char *name, enum hil_msg_kind kind, size_t *n)
{
    *n = 0;
    const struct chan *c = NULL;
    for (int i = 0; i < r->nch; i++)
        if (!strcmp(r->ch[i].name, name))
            c = &r->ch[i];
    if (!c)
        return NULL;
    const struct hil_msg_type *t = &hil_msg_types[kind];
    char *out = calloc(c->n ? c->n : 1, t->size);
    size_t off = 0;
    for (size_t i = 0; i < c->n; i++) {
        uint32_t len;
        memcpy(&len, c->data + off, 4);
        if (t->decode(c->data + off + 4, (int)len, out + *n * t->size) == 0)
            (*n)++;
        off += 4 + len;
    }
    return out;
}

/* A short circle of two axes: R 10 mm at 3000 mm/min, counter-clockwise. */
static const char *const short_circle[] = {
    "--set", "motion.radius_mm=10",   "--set", "motion.feed_mm_min=3000",
    "--set", "motion.direction=ccw", "--set", "bench.duration_s=2.6", NULL};

static int run_circle(const char *name, const char *const *extra)
{
    const char *args[32];
    int n = 0;
    for (int i = 0; short_circle[i]; i++)
        args[n++] = short_circle[i];
    for (int i = 0; extra && extra[i] && n < 30; i++)
        args[n++] = extra[i];
    args[n] = NULL;
    return proc_hil_run("scenarios/contour/circle.ini", dir(name), inst, args, log_,
                        sizeof log_, 300);
}

/* An error of hil run for a scenario file written here. */
static int refused(const char *ini_text, const char *const *extra, const char *want1,
                   const char *want2)
{
    char ini[300];
    snprintf(ini, sizeof ini, "%s/bad.ini", base);
    FILE *f = fopen(ini, "w");
    if (!f)
        return 0;
    fputs(ini_text, f);
    fclose(f);
    int st = proc_hil_run(ini, dir("bad"), inst, extra, log_, sizeof log_, 60);
    return st != 0 && strstr(log_, want1) && (!want2 || strstr(log_, want2)) &&
           access(file_in(dir("bad"), "run.lcm"), F_OK) != 0;
}

#define TWO_AXES                                                                               \
    "[bench]\nduration_s = 3\n[plant]\nparams = %s/params/paper.ini\n"                         \
    "[axis.x]\nparams = %s/params/paper.ini\n[axis.y]\nparams = %s/params/paper.ini\n"

/* The loop's frame against the bench's messages of the same tick, both axes. */
struct cmpr {
    hil_state_t *bs[2];
    hil_ctrl_t *bc[2];
    size_t n;
    long frames, differ;
    long first_bad;
};
static int frame(void *arg, const struct loop_frame *f)
{
    struct cmpr *c = arg;
    size_t k = (size_t)f->state->tick;
    bool same = f->naxes == 2 && k < c->n;
    for (int a = 0; a < 2 && same; a++)
        same = msg_equal(HIL_MSG_STATE, f->axis_state[a], &c->bs[a][k]) &&
               msg_equal(HIL_MSG_CTRL, f->axis_ctrl[a], &c->bc[a][k]);
    if (!same && c->first_bad < 0)
        c->first_bad = (long)k;
    c->differ += !same;
    c->frames++;
    return 0;
}

int main(void)
{
    snprintf(inst, sizeof inst, "taxes%d", (int)getpid());
    snprintf(base, sizeof base, "/tmp/hil-%s", inst);
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf %s && mkdir -p %s", base, base);
    if (system(cmd) != 0)
        return 1;
    char cwd[300];
    if (!getcwd(cwd, sizeof cwd))
        return 1;

    CHECK_CASE("one-axis scenarios write run.lcm byte for byte as before the axes (sha256 "
               "against the logs of f58b44e)") {
        static const struct {
            const char *name, *scen, *sets[5], *sha;
        } gold[] = {
            {"default", "scenarios/default.ini", {"--set", "bench.duration_s=0.8"},
             "aecec390168170cc696632c2da79acb1b543740ae791cc3853d1686237397cf6"},
            {"collision", "scenarios/paper/fig7-collision.ini",
             {"--set", "bench.duration_s=0.8", "--set", "fault.collision.start_s=0.5"},
             "73cd050736e910e16f6e7fb99266a222157ba8f0723c8cc0e9d26723d75ffdf0"},
            {"delay", "scenarios/paper/fig10-delay.ini", {"--set", "bench.duration_s=0.8"},
             "90239cbf9dc077ed99a002fd4bb796c58ef57b1df98cce482273a92e667b5533"},
            {"full", "scenarios/paper/fig9-full.ini", {"--set", "bench.duration_s=0.8"},
             "9223a7cf22d91489dd27bd4f551de95e3bc3d199e8a45451fc0f0d6d52751ae2"},
        };
        /* The bench record holds the instance's name: the figures are of "golden". */
        for (size_t i = 0; i < sizeof gold / sizeof gold[0]; i++) {
            int st = proc_hil_run(gold[i].scen, dir(gold[i].name), "golden", gold[i].sets, log_,
                                  sizeof log_, 120);
            char h[65];
            sha256(file_in(dir(gold[i].name), "run.lcm"), h);
            CHECK(st == 0 && !strcmp(h, gold[i].sha), "%s: exit %d, sha256 %s, recorded %s\n%s",
                  gold[i].name, st, h, gold[i].sha, st ? log_ : "");
        }
    }

    int cst = run_circle("calm", NULL);
    struct rec calm = {0};
    bool have_calm = cst == 0 && read_rec(file_in(dir("calm"), "run.lcm"), &calm) == 0;

    CHECK_CASE("a circle on two axes: a plantd per axis, Y's data on channels of its own as "
               "many as X's, and the references on the commanded circle") {
        CHECK(have_calm, "exit %d:\n%s", cst, log_);
        if (have_calm) {
            static const char *const chans[] = {"cmd", "drive", "state", "fb", "ctrl"};
            for (int i = 0; i < 5; i++) {
                char y[16];
                snprintf(y, sizeof y, "y.%s", chans[i]);
                size_t nx = 0, ny = 0;
                for (int j = 0; j < calm.nch; j++) {
                    if (!strcmp(calm.ch[j].name, chans[i]))
                        nx = calm.ch[j].n;
                    if (!strcmp(calm.ch[j].name, y))
                        ny = calm.ch[j].n;
                }
                CHECK(nx == 26000 && ny == nx, "%s: %zu messages, %s: %zu", chans[i], nx, y, ny);
            }
            CHECK(access(file_in(dir("calm"), "plantd.y.log"), F_OK) == 0 &&
                      access(file_in(dir("calm"), "params.y.ini"), F_OK) == 0,
                  "no plantd.y.log or params.y.ini in the run directory");
            size_t nx, ny;
            hil_ctrl_t *cx = decode_all(&calm, "ctrl", HIL_MSG_CTRL, &nx);
            hil_ctrl_t *cy = decode_all(&calm, "y.ctrl", HIL_MSG_CTRL, &ny);
            CHECK(cx && cy && nx == ny && nx > 20000, "ctrl %zu, y.ctrl %zu", nx, ny);
            if (cx && cy && nx == ny && nx > 20000) {
                /* The centre: where both axes start (their reference before the motion). */
                double x0 = cx[1000].x_ref_m, y0 = cy[1000].x_ref_m, rmax = 0, rmin = 1;
                double speed_max = 0, rall = 0;
                /* The circle from 0.539 s to 1.796 s: the lead-in is a half circle of
                 * R/2 (15.7 mm) with a ramp of 0.05 s to the feed after the start at
                 * 0.2 s; 0.6 .. 1.7 s lies well inside it. The lead arcs lie inside the
                 * circle. */
                for (size_t k = 1; k < nx; k++) {
                    double dx = cx[k].x_ref_m - x0, dy = cy[k].x_ref_m - y0, r = hypot(dx, dy);
                    if (k >= 6000 && k <= 17000) {
                        rmax = fmax(rmax, r);
                        rmin = fmin(rmin, r);
                    }
                    rall = fmax(rall, r);
                    speed_max = fmax(speed_max, hypot(cx[k].v_ref_mps, cy[k].v_ref_mps));
                }
                CHECK(fabs(rmax - 0.01) < 1e-9 && fabs(rmin - 0.01) < 1e-9 && rall < 0.01 + 1e-9,
                      "references on the circle between %.9f and %.9f m, at most %.9f m from "
                      "the centre (R 0.01 m)",
                      rmin, rmax, rall);
                CHECK(fabs(speed_max - 0.05) < 1e-6, "largest reference speed %.7f m/s, the "
                      "feed is 0.05 m/s", speed_max);
                size_t ns, nsy;
                hil_state_t *sx = decode_all(&calm, "state", HIL_MSG_STATE, &ns);
                hil_state_t *sy = decode_all(&calm, "y.state", HIL_MSG_STATE, &nsy);
                /* The tables moved the circle: both axes' travel about 20 mm. */
                double lo[2] = {1, 1}, hi[2] = {-1, -1};
                for (size_t k = 0; sx && sy && k < ns && k < nsy; k++) {
                    lo[0] = fmin(lo[0], sx[k].x_table_m), hi[0] = fmax(hi[0], sx[k].x_table_m);
                    lo[1] = fmin(lo[1], sy[k].x_table_m), hi[1] = fmax(hi[1], sy[k].x_table_m);
                }
                CHECK(fabs(hi[0] - lo[0] - 0.02) < 2e-4 && fabs(hi[1] - lo[1] - 0.02) < 2e-4,
                      "tables moved %.4f mm in X and %.4f mm in Y (a circle of 20 mm)",
                      (hi[0] - lo[0]) * 1e3, (hi[1] - lo[1]) * 1e3);
                free(sx);
                free(sy);
            }
            free(cx);
            free(cy);
        }
    }

    CHECK_CASE("the in-process loop on two axes gives the bench's messages of both axes, "
               "frame for frame (as test_e2e checks for one)") {
        CHECK(have_calm, "no bench run");
        struct scenario sc;
        struct hb_err e;
        char sets[4][64] = {"motion.radius_mm=10", "motion.feed_mm_min=3000",
                            "motion.direction=ccw", "bench.duration_s=2.6"};
        char *sv[4] = {sets[0], sets[1], sets[2], sets[3]};
        int rc = scenario_load(&sc, "scenarios/contour/circle.ini", sv, 4, &e);
        CHECK(rc == 0, "%s", e.msg);
        size_t ns[2], nc[2];
        hil_state_t *bs[2] = {decode_all(&calm, "state", HIL_MSG_STATE, &ns[0]),
                              decode_all(&calm, "y.state", HIL_MSG_STATE, &ns[1])};
        hil_ctrl_t *bc[2] = {decode_all(&calm, "ctrl", HIL_MSG_CTRL, &nc[0]),
                             decode_all(&calm, "y.ctrl", HIL_MSG_CTRL, &nc[1])};
        struct cmpr cm = {{bs[0], bs[1]}, {bc[0], bc[1]}, ns[1] < ns[0] ? ns[1] : ns[0], 0, 0, -1};
        if (rc == 0 && have_calm) {
            struct loop_hooks h = {.frame = frame, .arg = &cm};
            int64_t n = loop_run(&sc, &h, &e);
            CHECK(n == 26000, "loop_run: %lld: %s", (long long)n, e.msg);
            CHECK(cm.frames == 26000 && cm.differ == 0,
                  "%ld frames, %ld differ from the bench's (first at %ld)", cm.frames, cm.differ,
                  cm.first_bad);
            scenario_free(&sc);
        }
        for (int a = 0; a < 2; a++)
            free(bs[a]), free(bc[a]);
    }

    CHECK_CASE("hil log export --axis y gives Y's channels (its state as LCM's reader has "
               "it), --axis x the first axis's; an axis the log lacks is refused, naming those "
               "it has") {
        char hil[300], path[400];
        proc_bin("hil", hil, sizeof hil);
        snprintf(path, sizeof path, "%s", file_in(dir("calm"), "run.lcm"));
        size_t ny = 0;
        hil_state_t *sy = have_calm ? decode_all(&calm, "y.state", HIL_MSG_STATE, &ny) : NULL;
        static char out[1 << 23];
        char *argv[] = {hil, "log", "export", path, "--axis", "y", "--channels", "state", NULL};
        int st = proc_run(argv, out, sizeof out, 60);
        long rows = 0, same = 0;
        for (char *p = strchr(out, '\n'); p && p[1]; p = strchr(p + 1, '\n')) {
            long long tick;
            double xt;
            if (sscanf(p + 1, "%lld,%*[^,],%lf", &tick, &xt) == 2) {
                rows++;
                /* the CSV has 12 significant digits */
                same += sy && (size_t)tick < ny &&
                        fabs(xt - sy[tick].x_table_m) <= 1e-11 * fabs(sy[tick].x_table_m);
            }
        }
        CHECK(st == 0 && rows == 26000 && same == rows, "exit %d, %ld rows, %ld equal to "
              "y.state's x_table_m", st, rows, same);
        char *argx[] = {hil, "log", "export", path, "--axis", "x", "--channels", "state", NULL};
        st = proc_run(argx, out, sizeof out, 60);
        CHECK(st == 0 && !strstr(out, "note:"), "--axis x: exit %d", st);
        char *argq[] = {hil, "log", "export", path, "--axis", "q", NULL};
        st = proc_run(argq, out, sizeof out, 60);
        CHECK(st == 1 && strstr(out, "--axis q") && strstr(out, "x (the first), y"),
              "--axis q: exit %d: %.300s", st, out);
        free(sy);
    }

    CHECK_CASE("a campaign case of two axes (the in-process engine) leaves its resolved "
               "scenario as a run does: params.y.ini beside params.ini, and its scenario.ini "
               "loads again with Y's plant") {
        char hil[300];
        proc_bin("hil", hil, sizeof hil);
        char *argv[] = {hil, "campaign", "scenarios/campaigns/circular-test.ini", "--cases", "29",
                        "--out", (char *)dir("camp"), "--quiet", NULL};
        int st = proc_run(argv, log_, sizeof log_, 120);
        char cs[400];
        snprintf(cs, sizeof cs, "%s/cases/00029", dir("camp"));
        struct scenario sc;
        struct hb_err e;
        int rc = st == 0 ? scenario_load(&sc, file_in(cs, "scenario.ini"), NULL, 0, &e) : -1;
        CHECK(st == 0 && access(file_in(cs, "params.y.ini"), F_OK) == 0 && rc == 0,
              "exit %d, load %d: %s\n%s", st, rc, rc == -1 ? "" : e.msg, log_);
        if (rc == 0) {
            CHECK(sc.naxes == 2 && sc.axes[1].plant.mass_kg == 175, "axes %d, Y's mass %g",
                  sc.naxes, sc.axes[1].plant.mass_kg);
            scenario_free(&sc);
        }
    }

    CHECK_CASE("kill -9 of the Y axis's plantd mid-run: every message of every channel the "
               "same as the undisturbed run's") {
        CHECK(have_calm, "no undisturbed run");
        int st = run_circle("killy", (const char *[]){"--kill", "plantd.y@1.2", NULL});
        struct rec k;
        CHECK(st == 0 && strstr(log_, "plantd.y died"), "exit %d:\n%s", st, log_);
        if (have_calm && st == 0 && read_rec(file_in(dir("killy"), "run.lcm"), &k) == 0) {
            int compared = 0;
            for (int i = 0; i < calm.nch; i++) {
                if (!strcmp(calm.ch[i].name, "event"))
                    continue; /* the kill and the restart are events */
                const struct chan *a = &calm.ch[i], *b = NULL;
                for (int j = 0; j < k.nch; j++)
                    if (!strcmp(k.ch[j].name, a->name))
                        b = &k.ch[j];
                CHECK(b && a->n == b->n && a->bytes == b->bytes &&
                          !memcmp(a->data, b->data, a->bytes),
                      "channel %s differs (%zu and %zu messages)", a->name, a->n, b ? b->n : 0);
                compared++;
            }
            CHECK(compared == 11, "%d data channels compared (bench + 5 per axis)", compared);
            free_rec(&k);
        }
    }

    CHECK_CASE("[fault.NAME] axis = y: an encoder loss on Y's scale stops Y's counter, not "
               "X's") {
        int st = run_circle("faulty", (const char *[]){"--set", "fault.lost.kind=encoder_loss",
                                                       "--set", "fault.lost.axis=y", "--set",
                                                       "fault.lost.start_s=1.0", "--set",
                                                       "fault.lost.channel=scale", NULL});
        struct rec f;
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        if (st == 0 && read_rec(file_in(dir("faulty"), "run.lcm"), &f) == 0) {
            size_t nx, ny;
            hil_fb_t *fx = decode_all(&f, "fb", HIL_MSG_FB, &nx);
            hil_fb_t *fy = decode_all(&f, "y.fb", HIL_MSG_FB, &ny);
            CHECK(fx && fy && nx == 26000 && ny == nx, "fb %zu, y.fb %zu", nx, ny);
            if (fx && fy && nx == 26000 && ny == nx) {
                bool y_frozen = true, x_moves = false;
                for (size_t k = 10001; k < 20000; k++) {
                    y_frozen &= fy[k].scale_counts == fy[10001].scale_counts;
                    x_moves |= fx[k].scale_counts != fx[10001].scale_counts;
                }
                CHECK(y_frozen && x_moves, "after 1.0 s: Y's scale frozen %d, X's moving %d",
                      y_frozen, x_moves);
            }
            free(fx);
            free(fy);
            free_rec(&f);
        }
    }

    CHECK_CASE("bad input about axes is refused before anything starts, naming file, line "
               "and axis") {
        char t[2000];
        snprintf(t, sizeof t, TWO_AXES "[motion]\nprofile = circle\nradius_mm = 10\n"
                 "[fault.f]\nkind = collision\naxis = z\n", cwd, cwd, cwd);
        CHECK(refused(t, NULL, "bad.ini:14: [fault.f] axis = 'z'", "no axis z (its axes: x, y)"),
              "a fault on axis z:\n%s", log_);
        snprintf(t, sizeof t, TWO_AXES "[motion]\nprofile = circle\nradius_mm = 80\n", cwd, cwd,
                 cwd);
        CHECK(refused(t, NULL, "[motion] radius_mm = '80'", "leaves axis x's stroke"),
              "a circle of R 80 mm on a stroke of 150 mm:\n%s", log_);
        snprintf(t, sizeof t, TWO_AXES "x0_m = 0.14\n[motion]\nprofile = line\ndx_mm = 1\n"
                 "dy_mm = 20\n", cwd, cwd, cwd);
        CHECK(refused(t, NULL, "[motion] dy_mm = '20'", "leaves axis y's stroke"),
              "a line off Y's stroke:\n%s", log_);
        snprintf(t, sizeof t, TWO_AXES "[axis.q]\nmass_kg = 80\n", cwd, cwd, cwd);
        CHECK(refused(t, NULL, "[axis.q]", "an axis is called x, y or z"), "axis q:\n%s", log_);
        snprintf(t, sizeof t, TWO_AXES "kp_gain = 3\n", cwd, cwd, cwd);
        CHECK(refused(t, NULL, "bad.ini:9: [axis.y] kp_gain = '3'", "not a key of an axis"),
              "a typo in an axis section:\n%s", log_);
        snprintf(t, sizeof t, "[bench]\nduration_s = 3\n[motion]\nprofile = circle\n");
        CHECK(refused(t, NULL, "profile = circle moves two axes", NULL), "a circle on one "
              "axis:\n%s", log_);
        snprintf(t, sizeof t, TWO_AXES "[motion]\nprofile = reciprocal\n", cwd, cwd, cwd);
        CHECK(refused(t, NULL, "a scenario of 2 axes moves along a path", NULL),
              "a one-axis profile on two axes:\n%s", log_);
        snprintf(t, sizeof t, TWO_AXES "[motion]\nprofile = circle\nradius_mm = 10\n", cwd, cwd,
                 cwd);
        CHECK(refused(t, (const char *[]){"--kill", "plantd.z@1", NULL}, "--kill plantd.z",
                      "plantd plantd.y"),
              "--kill of an axis the bench lacks:\n%s", log_);
        snprintf(t, sizeof t, TWO_AXES "[motion]\nprofile = circle\nradius_mm = 10\n"
                 "feed_mm_min = 5000\naccel_mps2 = 0.01\n", cwd, cwd, cwd);
        CHECK(refused(t, NULL, "[motion] accel_mps2 = '0.01'", "within the lead-in arc"),
              "a ramp longer than the lead-in:\n%s", log_);
    }

    if (have_calm)
        free_rec(&calm);
    snprintf(cmd, sizeof cmd, "rm -rf %s", base);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", base);
    return check_done();
}
