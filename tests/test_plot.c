/* The plots' text as a person reads it: a name in a title, key or label (an effect, a
 * scenario key, a value) prints as written. gnuplot's enhanced text makes "_a" of
 * friction_asymmetry a subscript a, so a name goes into a plot through plot_text
 * (escaped) or under noenhanced text (plot/plot.h). Each case takes a script from the
 * function that writes it and renders it with gnuplot's svg terminal in place of the
 * PNG one: the SVG's text shows what gnuplot made of each string (a subscript is a
 * tspan of its own). Needs gnuplot, as hil's plots do. */
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "check.h"
#include "doctor/doctor.h"
#include "plot/plot.h"

static char tmp[64];

/* script with each PNG terminal replaced by svg (same size and text mode). */
static char *as_svg(const char *script)
{
    static const char *const from[] = {"terminal pngcairo ", "terminal png "};
    size_t n = strlen(script);
    char *o = malloc(2 * n + 1), *w = o;
    for (const char *s = script; *s;) {
        size_t k = 0;
        for (; k < 2; k++)
            if (!strncmp(s, from[k], strlen(from[k])))
                break;
        if (k < 2) {
            w += sprintf(w, "terminal svg ");
            s += strlen(from[k]);
        } else
            *w++ = *s++;
    }
    *w = 0;
    return o;
}

/* The text of file name in tmp (malloc'd), or NULL. */
static char *slurp(const char *name)
{
    char path[256];
    snprintf(path, sizeof path, "%s/%s", tmp, name);
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    char *b = malloc(1 << 20);
    size_t n = fread(b, 1, (1 << 20) - 1, f);
    b[n] = 0;
    fclose(f);
    return b;
}

static void put(const char *name, const char *text)
{
    char path[256];
    snprintf(path, sizeof path, "%s/%s", tmp, name);
    FILE *f = fopen(path, "w");
    if (!f) {
        CHECK_FAIL("cannot write %s", path);
        return;
    }
    fputs(text, f);
    fclose(f);
}

/* Renders script (its PNGs as SVG) in tmp; 0 or what plot_gnuplot returned. */
static int render(const char *script)
{
    char *svg = as_svg(script);
    struct hb_err e = {0};
    int rc = plot_gnuplot(tmp, svg, &e);
    if (rc < 0)
        CHECK_FAIL("gnuplot: %s", e.msg);
    free(svg);
    return rc;
}

int main(void)
{
    snprintf(tmp, sizeof tmp, "/tmp/test_plot.XXXXXX");
    if (!mkdtemp(tmp)) {
        CHECK_FAIL("mkdtemp %s", tmp);
        return check_done();
    }

    CHECK_CASE("plot_text: each control character of enhanced text behind a backslash, a "
               "quote doubled, a text cut before a character that does not fit whole")
    {
        char out[128];
        CHECK(!strcmp(plot_text("friction_asymmetry", out, sizeof out), "friction\\_asymmetry"),
              "%s", out);
        plot_text("x^2 {y} @z ~w &v \\u 'q'", out, sizeof out);
        CHECK(!strcmp(out, "x\\^2 \\{y\\} \\@z \\~w \\&v \\\\u ''q''"), "%s", out);
        CHECK(!strcmp(plot_text("a_b", out, 3), "a"), "'%s': the escaped _ does not fit", out);
        CHECK(!strcmp(plot_text("ab", out, 3), "ab"), "%s", out);
    }

    CHECK_CASE("gnuplot prints plot_text's friction_asymmetry as written in enhanced text, "
               "and the name unescaped with a subscript (what the other cases look for)")
    {
        char t[128], script[512];
        snprintf(script, sizeof script,
                 "set terminal svg enhanced\nset output 'a.svg'\nset title '%s'\nplot x\n"
                 "set output 'b.svg'\nset title 'friction_asymmetry'\nplot x\nset output\n",
                 plot_text("friction_asymmetry x^2", t, sizeof t));
        if (render(script) == 0) {
            char *a = slurp("a.svg"), *b = slurp("b.svg");
            CHECK(a && strstr(a, ">friction_asymmetry x^2<"), "escaped: %s",
                  a ? "not one text" : "no a.svg");
            CHECK(b && !strstr(b, "friction_asymmetry") && strstr(b, ">friction<"),
                  "unescaped: %s", b ? "not a subscript" : "no b.svg");
            free(a), free(b);
        }
    }

    CHECK_CASE("hil doctor's step plots: the effect friction_asymmetry is titled as written "
               "(its file name unescaped); acceleration's mm/s^2 keeps its superscript 2")
    {
        struct doctor_result *r = calloc(1, sizeof *r);
        r->nsteps = 2;
        r->steps[0].effect = DOCTOR_FRICTION_ASYMMETRY;
        r->steps[0].signature = DOCTOR_VAR_F_VELOCITY;
        r->steps[1].effect = DOCTOR_MASS;
        r->steps[1].signature = DOCTOR_VAR_F_ACCEL;
        char script[4096];
        int n = plot_doctor_script(r, script, sizeof script);
        CHECK(n > 0 && n < (int)sizeof script, "length %d", n);
        CHECK(strstr(script, "set title 'Step 1: friction\\_asymmetry. "), "%s", script);
        CHECK(strstr(script, "set output 'residual_step1_friction_asymmetry.png'"), "%s",
              script);
        put("residual_time.dat", "0 1 2 3 4\n1 2 3 4 5\n2 1 0 1 2\n");
        put("residual_step1.dat", "-1 0.5 0.1\n0 0 0\n1 -0.5 -0.1\n");
        put("residual_step2.dat", "-1 0.5 0.1\n0 0 0\n1 -0.5 -0.1\n");
        if (render(script) == 0) {
            char *s1 = slurp("residual_step1_friction_asymmetry.png"),
                 *s2 = slurp("residual_step2_mass.png");
            CHECK(s1 && strstr(s1, "Step 1: friction_asymmetry. force residual of eq. 1"), "%s",
                  s1 ? "the name is not one text" : "no plot of step 1");
            CHECK(s1 && !strstr(s1, "\\_"), "a backslash printed");
            CHECK(s2 && strstr(s2, "acceleration (mm/s</tspan>") && !strstr(s2, "mm/s^2"), "%s",
                  s2 ? "mm/s^2 without its superscript" : "no plot of step 2");
            free(s1), free(s2);
        }
        free(r);
    }

    CHECK_CASE("hil sweep's overlays: the key plant.mass_kg and a value x_y print as written "
               "in titles and keys")
    {
        char *v[] = {"60", "x_y"};
        char script[8192];
        int n = plot_sweep_script("plant.mass_kg", v, 2, script, sizeof script);
        CHECK(n > 0 && n < (int)sizeof script, "length %d", n);
        put("overlay.dat", "0 0 0 0 0\n0.1 1 2 1 2\n0.2 2 1 2 1\n");
        if (render(script) == 0) {
            char *p = slurp("overlay.png"), *f = slurp("overlay_fe.png");
            CHECK(p && strstr(p, ">Response for plant.mass_kg<") &&
                      strstr(p, ">plant.mass_kg = 60<") && strstr(p, ">plant.mass_kg = x_y<"),
                  "%s", p ? "a name is not one text" : "no overlay.png");
            CHECK(f && strstr(f, ">plant.mass_kg = 60<") && strstr(f, ">plant.mass_kg = x_y<"),
                  "%s", f ? "a name is not one text" : "no overlay_fe.png");
            free(p), free(f);
        }
    }

    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmp);
    if (system(cmd) != 0)
        fprintf(stderr, "test_plot: could not remove %s\n", tmp);
    return check_done();
}
