/* test_conf: the INI reader (common/conf.h) against its header's contract and the INI
 * files a user may hand it, written here byte for byte:
 * - every entry remembers "path:line" of its line, counted over comments, blank lines
 *   and section headers; every error message starts with the origin of what is wrong
 *   (the file's line, the path itself, or "--set");
 * - conf_load refuses, with -EINVAL naming the line: a line that is no INI (one with no
 *   key before its '=' too), a key outside any section, a duplicate key (also across a
 *   repeated section), a line too long; of several errors the first line is named, so
 *   that fixing it and loading again meets no earlier one; an indented line (inih's
 *   continuation) is a setting of its own or refused, never glued to the one above; with
 *   -EINVAL: a file with no key at all (empty, comments only, sections only);
 *   with -ENOENT, -EISDIR, -EINVAL, -EFBIG: a missing path, a directory, a device, a
 *   file over INFILE_MAX_INI bytes;
 * - nothing is cut without a word: a long value, key or section name either loads whole
 *   or is refused, and the tail of a long line (or comment) never becomes a setting;
 * - the typed getters: 1 and the value when present, 0 and *out untouched when absent,
 *   a negative errno with *out untouched and a message naming origin, key and value when
 *   malformed (a number with trailing junk, an overflow, nan, a bool that is neither);
 * - conf_set's section.key=value (the section may hold dots) replaces a loaded entry with
 *   origin "--set"; conf_unused names the first key no getter consumed, by file:line;
 *   conf_sections counts distinct sections in file order; conf_path resolves against the
 *   file's directory; conf_write's INI reads back to the same entries. */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/conf.h"
#include "common/infile.h"
#include "tests/check.h"
#include "tests/unit.h"

static char dir[128];

/* Writes text to dir/name; returns the path (one of a few static buffers). */
static const char *put(const char *name, const char *text)
{
    return unit_write(unit_path(dir, name), text, strlen(text));
}

/* "path:line" as an origin reads. */
static const char *at(const char *path, int line)
{
    static char s[4][300];
    static int k;
    char *o = s[k++ % 4];
    snprintf(o, 300, "%s:%d", path, line);
    return o;
}

static bool starts(const char *s, const char *prefix)
{
    return !strncmp(s, prefix, strlen(prefix));
}

/* Loads text as dir/name; returns conf_load's code, the message in e. */
static int load_text(struct conf *c, const char *name, const char *text, struct hb_err *e)
{
    const char *p = put(name, text);
    e->msg[0] = 0;
    return conf_load(c, p, e);
}

/* Loads text as dir/name and frees what loaded: conf_load's code, and in *first whether
 * its message starts with the origin of line, for the files refused at one line. */
static int load_at(struct conf *c, const char *name, const char *text, int line, bool *first,
                   struct hb_err *e)
{
    int rc = load_text(c, name, text, e);
    *first = starts(e->msg, at(unit_path(dir, name), line));
    conf_free(c);
    return rc;
}

/* A string of n copies of ch. */
static char *rep(char ch, size_t n)
{
    char *s = malloc(n + 1);
    if (!s)
        abort();
    memset(s, ch, n);
    s[n] = 0;
    return s;
}

int main(void)
{
    if (!unit_scratch(dir, sizeof dir, "test_conf", 0700))
        return check_done();
    struct hb_err e;
    struct conf c;

    CHECK_CASE("values and their file:line, over comments, blank lines and sections")
    {
        const char *p = put("basic.ini", "; a comment\n"
                                         "# another one\n"
                                         "\n"
                                         "[bench]\n"
                                         "frame_hz = 10000\n"
                                         "name = first run ; what follows ; is a comment\n"
                                         "\n"
                                         "[plant]\n"
                                         "mass_kg=80\n"
                                         "spaced   =   padded value   \n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        if (rc == 0) {
            const struct conf_entry *hz = conf_find(&c, "bench", "frame_hz");
            const struct conf_entry *nm = conf_find(&c, "bench", "name");
            const struct conf_entry *mk = conf_find(&c, "plant", "mass_kg");
            CHECK(hz && !strcmp(hz->value, "10000") && !strcmp(hz->origin, at(p, 5)) &&
                      hz->line == 5,
                  "frame_hz: %s at %s", hz ? hz->value : "-", hz ? hz->origin : "-");
            CHECK(nm && !strcmp(nm->value, "first run"), "name: '%s'", nm ? nm->value : "-");
            CHECK(mk && !strcmp(mk->value, "80") && mk->line == 9 &&
                      !strcmp(mk->origin, at(p, 9)),
                  "mass_kg: %s at %s", mk ? mk->value : "-", mk ? mk->origin : "-");
            const struct conf_entry *sp = conf_find(&c, "plant", "spaced");
            CHECK(sp && !strcmp(sp->value, "padded value"), "spaced: '%s'",
                  sp ? sp->value : "-");
            CHECK(conf_find(&c, "plant", "frame_hz") == NULL,
                  "a key is found in its section only");
            CHECK(conf_find(&c, "bench", "missing") == NULL, "an absent key is NULL");
            CHECK(!strcmp(c.path, p) && !strcmp(c.dir, dir), "path '%s', dir '%s'", c.path,
                  c.dir);
        }
        conf_free(&c);
        CHECK(c.n == 0 && c.v == NULL, "conf_free empties it");
    }

    CHECK_CASE("an indented line is a setting or refused, never glued to the one above")
    {
        int rc = load_text(&c, "indent.ini", "[a]\nk1 = 1\n  k2 = 2\n", &e);
        if (rc == 0) {
            const struct conf_entry *k1 = conf_find(&c, "a", "k1");
            const struct conf_entry *k2 = conf_find(&c, "a", "k2");
            CHECK(k1 && !strcmp(k1->value, "1") && k2 && !strcmp(k2->value, "2"),
                  "k1 '%s', k2 '%s'", k1 ? k1->value : "-", k2 ? k2->value : "-");
        } else {
            CHECK(rc == -EINVAL && strstr(e.msg, ":3"), "rc %d: %s", rc, e.msg);
        }
        conf_free(&c);
    }

    CHECK_CASE("CRLF line ends and a UTF-8 byte-order mark are not part of names or values")
    {
        int rc =
            load_text(&c, "crlf.ini", "\xEF\xBB\xBF[bench]\r\nmode = fast\r\nn = 3\r\n", &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        const struct conf_entry *m = rc == 0 ? conf_find(&c, "bench", "mode") : NULL;
        long n = 0;
        CHECK(m && !strcmp(m->value, "fast"), "mode '%s'", m ? m->value : "(none)");
        CHECK(rc == 0 && conf_int(&c, "bench", "n", &n, &e) == 1 && n == 3, "n %ld: %s", n,
              e.msg);
        conf_free(&c);
    }

    CHECK_CASE("an empty value is present and empty; a number getter refuses it by origin")
    {
        const char *p = put("empty.ini", "[s]\nname =\nx =\n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        char out[16] = "untouched";
        CHECK(rc == 0 && conf_str(&c, "s", "name", out, sizeof out, &e) == 1 && !out[0],
              "name '%s'", out);
        double x = 7;
        e.msg[0] = 0;
        rc = conf_double(&c, "s", "x", &x, &e);
        CHECK(rc < 0 && x == 7 && starts(e.msg, at(p, 3)) && strstr(e.msg, "x"),
              "rc %d, x %g: %s", rc, x, e.msg);
        conf_free(&c);
    }

    CHECK_CASE("a line that is no INI is refused naming its line")
    {
        static const char *const bad[] = {
            "[s]\nk = 1\nthis is not a setting\n", /* no = */
            "[s]\nk = 1\n[unclosed\n",             /* no ] */
            "[s]\nk = 1\n= 3\n",                   /* no key */
            "[s]\nk = 1\n: 3\n",                   /* no key, inih's other separator */
        };
        for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
            bool first;
            int rc = load_at(&c, "syntax.ini", bad[i], 3, &first, &e);
            CHECK(rc == -EINVAL && first, "case %zu: rc %d: %s", i, rc, e.msg);
        }
    }

    CHECK_CASE("a key before any [section] is refused naming its line")
    {
        bool first;
        int rc = load_at(&c, "nosec.ini", "# header\nk = 1\n[s]\nj = 2\n", 2, &first, &e);
        CHECK(rc == -EINVAL && first, "rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("a duplicate key is refused naming both lines")
    {
        const char *p = put("dup.ini", "[s]\nk = 1\nj = 2\nk = 3\n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == -EINVAL && starts(e.msg, at(p, 4)) && strstr(e.msg, at(p, 2)) &&
                  strstr(e.msg, "k"),
              "rc %d: %s", rc, e.msg);
        conf_free(&c);
    }

    CHECK_CASE("a repeated section adds to the first; a key set in both is a duplicate")
    {
        const char *p = put("resec.ini", "[a]\nk = 1\n[b]\nx = 2\n[a]\nj = 3\n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        if (rc == 0) {
            const struct conf_entry *j = conf_find(&c, "a", "j");
            CHECK(conf_find(&c, "a", "k") && j && !strcmp(j->value, "3") && j->line == 6,
                  "[a] j at %s", j ? j->origin : "(none)");
            char names[4][64];
            size_t n = conf_sections(&c, "", names, 4);
            CHECK(n == 2 && !strcmp(names[0], "a") && !strcmp(names[1], "b"),
                  "%zu sections: %s %s", n, n > 0 ? names[0] : "", n > 1 ? names[1] : "");
        }
        conf_free(&c);
        p = put("resec2.ini", "[a]\nk = 1\n[b]\nx = 2\n[a]\nk = 3\n");
        rc = conf_load(&c, p, &e);
        CHECK(rc == -EINVAL && starts(e.msg, at(p, 6)) && strstr(e.msg, at(p, 2)), "rc %d: %s",
              rc, e.msg);
        conf_free(&c);
    }

    CHECK_CASE("of several errors the first line is reported")
    {
        /* Fixing the reported line and running again must not meet an earlier one. */
        bool first;
        int rc = load_at(&c, "many.ini", "[s]\nk = 1\nk = 2\nk = 3\n", 3, &first, &e);
        CHECK(rc == -EINVAL && first, "rc %d: %s", rc, e.msg);
        rc = load_at(&c, "many2.ini", "[s]\nk = 1\nnot a setting\nk = 3\n", 3, &first, &e);
        CHECK(rc == -EINVAL && first, "rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("a file with no key is refused: empty, comments only, sections only")
    {
        static const char *const none[] = {"", "; only\n# comments\n\n", "[a]\n[b]\n"};
        for (size_t i = 0; i < sizeof none / sizeof *none; i++) {
            const char *p = put("none.ini", none[i]);
            e.msg[0] = 0;
            int rc = conf_load(&c, p, &e);
            CHECK(rc == -EINVAL && starts(e.msg, p), "case %zu: rc %d: %s", i, rc, e.msg);
            conf_free(&c);
        }
    }

    CHECK_CASE("what is no file is refused by its path: missing, a directory, a device")
    {
        char missing[200];
        snprintf(missing, sizeof missing, "%s/no-such.ini", dir);
        int rc = conf_load(&c, missing, &e);
        CHECK(rc == -ENOENT && starts(e.msg, missing), "missing: rc %d: %s", rc, e.msg);
        conf_free(&c);
        rc = conf_load(&c, dir, &e);
        CHECK(rc == -EISDIR && starts(e.msg, dir), "directory: rc %d: %s", rc, e.msg);
        conf_free(&c);
        rc = conf_load(&c, "/dev/zero", &e);
        CHECK(rc == -EINVAL && starts(e.msg, "/dev/zero"), "/dev/zero: rc %d: %s", rc, e.msg);
        conf_free(&c);
    }

    CHECK_CASE("a file of INFILE_MAX_INI bytes loads, one byte more is -EFBIG")
    {
        /* Comment lines fill it; one setting at the end proves it was read to the end. */
        size_t max = (size_t)INFILE_MAX_INI;
        const char *tail = "[s]\nlast = yes\n";
        char *text = malloc(max + 2);
        if (!text)
            abort();
        size_t body = max - strlen(tail);
        for (size_t i = 0; i < body; i += 100) {
            size_t n = body - i < 100 ? body - i : 100;
            memset(text + i, 'c', n);
            text[i] = ';';
            text[i + n - 1] = '\n';
        }
        memcpy(text + body, tail, strlen(tail) + 1);
        const char *p = put("big.ini", text);
        int rc = conf_load(&c, p, &e);
        const struct conf_entry *last = rc == 0 ? conf_find(&c, "s", "last") : NULL;
        CHECK(rc == 0 && last && !strcmp(last->value, "yes"), "rc %d: %s", rc, e.msg);
        conf_free(&c);
        text[0] = '\n';
        memmove(text + 1, text, max + 1); /* one more byte: a blank first line */
        text[0] = '\n';
        p = put("big.ini", text);
        rc = conf_load(&c, p, &e);
        CHECK(rc == -EFBIG && starts(e.msg, p), "rc %d: %s", rc, e.msg);
        conf_free(&c);
        free(text);
    }

    CHECK_CASE("a long value loads whole or is refused naming its line, never cut")
    {
        int loaded = 0, refused = 0;
        for (size_t n = 150; n <= 300; n++) {
            char *v = rep('v', n);
            char text[400];
            snprintf(text, sizeof text, "[s]\nfirst = 1\nkey = %s\nafter = 2\n", v);
            const char *p = put("long.ini", text);
            e.msg[0] = 0;
            int rc = conf_load(&c, p, &e);
            if (rc == 0) {
                const struct conf_entry *k = conf_find(&c, "s", "key");
                CHECK(k && strlen(k->value) == n && conf_find(&c, "s", "after") && c.n == 3,
                      "value of %zu: %zu loaded, %zu entries", n, k ? strlen(k->value) : 0,
                      c.n);
                loaded++;
            } else {
                CHECK(rc == -EINVAL && starts(e.msg, at(p, 3)), "value of %zu: rc %d: %s", n,
                      rc, e.msg);
                refused++;
            }
            conf_free(&c);
            free(v);
        }
        /* The bench's files have lines of some 100 characters: those must load. */
        CHECK(loaded > 0 && refused > 0, "%d loaded, %d refused", loaded, refused);
    }

    CHECK_CASE("the tail of a long line or comment never becomes a setting")
    {
        /* Past any buffer, each tail looks like a setting of its own. */
        char *pad = rep('p', 5000);
        char text[6000];
        snprintf(text, sizeof text, "[s]\nk = 1\n; %s evil = 1\n", pad);
        const char *p = put("tail.ini", text);
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0 ? c.n == 1 : rc == -EINVAL && starts(e.msg, at(p, 3)),
              "comment: rc %d, %zu entries: %s", rc, c.n, e.msg);
        conf_free(&c);
        snprintf(text, sizeof text, "[s]\nk = %s\n[evil]\nx = 1\n", pad);
        p = put("tail.ini", text);
        rc = conf_load(&c, p, &e);
        CHECK(rc == -EINVAL && starts(e.msg, at(p, 2)), "value: rc %d: %s", rc, e.msg);
        conf_free(&c);
        free(pad);
    }

    CHECK_CASE("a long key or section name loads whole or is refused, never cut")
    {
        for (size_t n = 40; n <= 120; n += 1) {
            char *name = rep('n', n);
            char text[400];
            snprintf(text, sizeof text, "[s]\n%s = 1\n", name);
            const char *p = put("key.ini", text);
            int rc = conf_load(&c, p, &e);
            CHECK(rc == 0 ? conf_find(&c, "s", name) != NULL
                          : rc == -EINVAL && starts(e.msg, at(p, 2)),
                  "key of %zu: rc %d: %s", n, rc, e.msg);
            conf_free(&c);
            snprintf(text, sizeof text, "[%s]\nk = 1\n", name);
            p = put("sec.ini", text);
            rc = conf_load(&c, p, &e);
            CHECK(rc == 0 ? conf_find(&c, name, "k") != NULL
                          : rc == -EINVAL && strstr(e.msg, p),
                  "section of %zu: rc %d: %s", n, rc, e.msg);
            conf_free(&c);
            free(name);
        }
    }

    /* A file for the getters: each line a case. */
    const char *gp = put("typed.ini", "[t]\n"
                                      "d_ok = -1.5e3\n"                /* 2 */
                                      "d_junk = 1.5x\n"                /* 3 */
                                      "d_nan = nan\n"                  /* 4 */
                                      "d_inf = inf\n"                  /* 5 */
                                      "d_big = 1e999\n"                /* 6 */
                                      "i_ok = -42\n"                   /* 7 */
                                      "i_frac = 4.2\n"                 /* 8 */
                                      "i_big = 99999999999999999999\n" /* 9 */
                                      "b_on = on\n"                    /* 10 */
                                      "b_off = off\n"                  /* 11 */
                                      "b_bad = maybe\n"                /* 12 */
                                      "s = hello\n"                    /* 13 */
                                      "en = realtime\n"                /* 14 */
                                      "en_bad = fast\n");              /* 15 */
    int grc = conf_load(&c, gp, &e);
    if (grc < 0)
        CHECK_FAIL("%s: rc %d: %s", gp, grc, e.msg);

    CHECK_CASE("conf_double: a finite number, or -EINVAL by origin with *out untouched")
    {
        double v = 0;
        CHECK(conf_double(&c, "t", "d_ok", &v, &e) == 1 && v == -1500, "d_ok %g", v);
        static const struct {
            const char *key;
            int line;
        } bad[] = {{"d_junk", 3}, {"d_nan", 4}, {"d_inf", 5}, {"d_big", 6}};
        for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
            v = 7;
            e.msg[0] = 0;
            int rc = conf_double(&c, "t", bad[i].key, &v, &e);
            CHECK(rc < 0 && v == 7 && starts(e.msg, at(gp, bad[i].line)) &&
                      strstr(e.msg, bad[i].key),
                  "%s: rc %d, v %g: %s", bad[i].key, rc, v, e.msg);
        }
        v = 7;
        CHECK(conf_double(&c, "t", "absent", &v, &e) == 0 && v == 7, "absent: v %g", v);
    }

    CHECK_CASE("conf_int: a whole number in range, or -EINVAL by origin with *out untouched")
    {
        long v = 0;
        CHECK(conf_int(&c, "t", "i_ok", &v, &e) == 1 && v == -42, "i_ok %ld", v);
        v = 7;
        int rc = conf_int(&c, "t", "i_frac", &v, &e);
        CHECK(rc < 0 && v == 7 && starts(e.msg, at(gp, 8)) && strstr(e.msg, "4.2"),
              "i_frac: rc %d: %s", rc, e.msg);
        rc = conf_int(&c, "t", "i_big", &v, &e);
        CHECK(rc < 0 && v == 7 && starts(e.msg, at(gp, 9)), "i_big: rc %d, %ld: %s", rc, v,
              e.msg);
        CHECK(conf_int(&c, "t", "absent", &v, &e) == 0 && v == 7, "absent: %ld", v);
    }

    CHECK_CASE("conf_bool: on and off, or -EINVAL by origin with *out untouched")
    {
        bool b = false;
        CHECK(conf_bool(&c, "t", "b_on", &b, &e) == 1 && b, "b_on");
        CHECK(conf_bool(&c, "t", "b_off", &b, &e) == 1 && !b, "b_off");
        b = true;
        int rc = conf_bool(&c, "t", "b_bad", &b, &e);
        CHECK(rc < 0 && b && starts(e.msg, at(gp, 12)) && strstr(e.msg, "maybe"),
              "b_bad: rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("conf_str copies the whole value or refuses, never a cut one")
    {
        char out[6] = "xxxxx";
        CHECK(conf_str(&c, "t", "s", out, sizeof out, &e) == 1 && !strcmp(out, "hello"), "'%s'",
              out);
        char small[5] = "abcd";
        int rc = conf_str(&c, "t", "s", small, sizeof small, &e);
        CHECK(rc < 0 && !strcmp(small, "abcd") && starts(e.msg, at(gp, 13)), "rc %d '%s': %s",
              rc, small, e.msg);
    }

    CHECK_CASE("conf_enum: the index of the choice, or -EINVAL naming the choices")
    {
        static const char *const modes[] = {"lockstep", "realtime", NULL};
        int i = -1;
        CHECK(conf_enum(&c, "t", "en", modes, &i, &e) == 1 && i == 1, "en %d", i);
        i = -1;
        int rc = conf_enum(&c, "t", "en_bad", modes, &i, &e);
        CHECK(rc < 0 && i == -1 && starts(e.msg, at(gp, 15)) && strstr(e.msg, "lockstep") &&
                  strstr(e.msg, "realtime") && strstr(e.msg, "fast"),
              "rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("conf_unused names a key no getter consumed, by file:line")
    {
        /* The getters above consumed every key of typed.ini; one that nobody asks for: */
        int rc = conf_put(&c, "t", "never", "1", "elsewhere:9");
        CHECK(rc == 0, "conf_put: %d", rc);
        rc = conf_unused(&c, &e);
        CHECK(rc == -EINVAL && starts(e.msg, "elsewhere:9") && strstr(e.msg, "never"),
              "rc %d: %s", rc, e.msg);
        conf_find(&c, "t", "never");
        rc = conf_unused(&c, &e);
        CHECK(rc == 0, "all consumed: rc %d: %s", rc, e.msg);
    }
    conf_free(&c);

    CHECK_CASE("conf_unused of a fresh load names the first unconsumed key's line")
    {
        const char *p = put("unused.ini", "[a]\nx = 1\n\n[b]\ny = 2\nz = 3\n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        conf_find(&c, "a", "x");
        rc = conf_unused(&c, &e);
        CHECK(rc == -EINVAL && starts(e.msg, at(p, 5)) && strstr(e.msg, "y") &&
                  strstr(e.msg, "b"),
              "rc %d: %s", rc, e.msg);
        conf_free(&c);
    }

    CHECK_CASE("conf_set replaces a loaded value, origin --set; the section may hold dots")
    {
        const char *p = put("set.ini", "[bench]\nframe_hz = 10000\n[fault.a]\nkind = drop\n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        size_t n0 = c.n;
        rc = conf_set(&c, "bench.frame_hz=5000", &e);
        const struct conf_entry *hz = conf_find(&c, "bench", "frame_hz");
        CHECK(rc == 0 && hz && !strcmp(hz->value, "5000") && starts(hz->origin, "--set") &&
                  hz->line == 0 && c.n == n0,
              "rc %d: %s from %s, %zu entries", rc, hz ? hz->value : "-", hz ? hz->origin : "-",
              c.n);
        rc = conf_set(&c, "fault.a.kind=stick", &e);
        const struct conf_entry *k = conf_find(&c, "fault.a", "kind");
        CHECK(rc == 0 && k && !strcmp(k->value, "stick") && c.n == n0, "rc %d: %s", rc,
              k ? k->value : "-");
        rc = conf_set(&c, "fault.b.kind=drop", &e);
        CHECK(rc == 0 && conf_find(&c, "fault.b", "kind") && c.n == n0 + 1, "a new one: rc %d",
              rc);
        /* A malformed value from --set is named as such. */
        rc = conf_set(&c, "bench.duration_s=abc", &e);
        double d = 1;
        e.msg[0] = 0;
        int g = conf_double(&c, "bench", "duration_s", &d, &e);
        CHECK(rc == 0 && g < 0 && d == 1 && starts(e.msg, "--set") && strstr(e.msg, "abc"),
              "rc %d, getter %d: %s", rc, g, e.msg);
        conf_free(&c);
    }

    CHECK_CASE("conf_set refuses what is not section.key=value, changing nothing")
    {
        static const char *const bad[] = {"noequals", "nodot=1", ".key=1", "sec.=1", "=1"};
        conf_init(&c);
        for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
            e.msg[0] = 0;
            int rc = conf_set(&c, bad[i], &e);
            CHECK(rc == -EINVAL && e.msg[0] && c.n == 0, "'%s': rc %d, %zu entries: %s", bad[i],
                  rc, c.n, e.msg);
        }
        conf_free(&c);
    }

    CHECK_CASE("conf_put adds or replaces one entry, keeping one per key")
    {
        conf_init(&c);
        CHECK(c.n == 0 && conf_find(&c, "a", "b") == NULL, "an empty conf");
        int r1 = conf_put(&c, "a", "b", "1", "one");
        int r2 = conf_put(&c, "a", "b", "2", "two");
        const struct conf_entry *en = conf_find(&c, "a", "b");
        CHECK(r1 == 0 && r2 == 0 && c.n == 1 && en && !strcmp(en->value, "2") &&
                  !strcmp(en->origin, "two"),
              "%zu entries, '%s' from '%s'", c.n, en ? en->value : "-", en ? en->origin : "-");
        /* Many entries: the storage grows. */
        char key[16];
        for (int i = 0; i < 1000; i++) {
            snprintf(key, sizeof key, "k%d", i);
            conf_put(&c, "many", key, key, "loop");
        }
        en = conf_find(&c, "many", "k999");
        CHECK(c.n == 1001 && en && !strcmp(en->value, "k999"), "%zu entries", c.n);
        conf_free(&c);
    }

    CHECK_CASE("conf_path: relative to the file's directory; absolute and --set as given")
    {
        const char *p = put("paths.ini", "[s]\nrel = data/x.csv\nabs = /etc/hosts\n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        char out[512], want[512];
        const struct conf_entry *rel = conf_find(&c, "s", "rel");
        const struct conf_entry *abs = conf_find(&c, "s", "abs");
        snprintf(want, sizeof want, "%s/data/x.csv", dir);
        if (rel)
            conf_path(&c, rel, out, sizeof out);
        CHECK(rel && !strcmp(out, want), "rel: '%s', not '%s'", rel ? out : "-", want);
        if (abs)
            conf_path(&c, abs, out, sizeof out);
        CHECK(abs && !strcmp(out, "/etc/hosts"), "abs: '%s'", abs ? out : "-");
        conf_set(&c, "s.rel=mine.csv", &e);
        rel = conf_find(&c, "s", "rel");
        if (rel)
            conf_path(&c, rel, out, sizeof out);
        CHECK(rel && !strcmp(out, "mine.csv"), "--set: '%s'", rel ? out : "-");
        conf_free(&c);
    }

    CHECK_CASE("conf_sections: distinct sections of a prefix in file order, at most max")
    {
        const char *p =
            put("secs.ini", "[bench]\nk = 1\n[fault.b]\nk = 1\n[axis.x]\nk = 1\n"
                            "[fault.a]\nk = 1\n[fault.c]\nk = 1\n[fault.b]\nj = 2\n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        char names[4][64];
        size_t n = conf_sections(&c, "fault.", names, 4);
        CHECK(n == 3 && !strcmp(names[0], "fault.b") && !strcmp(names[1], "fault.a") &&
                  !strcmp(names[2], "fault.c"),
              "%zu: %s %s %s", n, names[0], names[1], names[2]);
        /* Past max nothing is written; the count is still the whole. */
        char two[3][64];
        snprintf(two[2], 64, "guard");
        n = conf_sections(&c, "fault.", two, 2);
        CHECK(n == 3 && !strcmp(two[0], "fault.b") && !strcmp(two[1], "fault.a") &&
                  !strcmp(two[2], "guard"),
              "%zu: %s %s %s", n, two[0], two[1], two[2]);
        CHECK(conf_sections(&c, "nothing.", names, 4) == 0, "no such prefix");
        conf_free(&c);
    }

    CHECK_CASE("conf_write: grouped by first appearance, origins commented, reads back")
    {
        const char *p = put("w.ini", "[a]\nx = 1\n[b]\ny = two words\n[a]\nz = 3\n");
        int rc = conf_load(&c, p, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        conf_set(&c, "b.added=/some/path", &e);
        char wpath[256];
        snprintf(wpath, sizeof wpath, "%s/written.ini", dir);
        FILE *f = fopen(wpath, "w");
        rc = f ? conf_write(&c, f) : -1;
        if (f)
            fclose(f);
        CHECK(rc == 0, "conf_write: %d", rc);
        uint8_t *buf = NULL;
        size_t len = 0;
        infile_read(wpath, INFILE_MAX_INI, &buf, &len, &e);
        const char *t = buf ? (const char *)buf : "";
        const char *sa = strstr(t, "[a]"), *sb = strstr(t, "[b]");
        const char *ix = strstr(t, "x = 1"), *iz = strstr(t, "z = 3");
        CHECK(sa && sb && ix && iz && sa < ix && ix < sb && iz < sb && !strstr(sb + 1, "[a]"),
              "not grouped:\n%s", t);
        CHECK(strstr(t, at(p, 6)) && strstr(t, "--set"), "origins not commented:\n%s", t);
        struct conf back;
        rc = conf_load(&back, wpath, &e);
        CHECK(rc == 0 && back.n == c.n, "read back: rc %d, %zu of %zu: %s", rc, back.n, c.n,
              e.msg);
        for (size_t i = 0; rc == 0 && i < c.n; i++) {
            const struct conf_entry *en = conf_find(&back, c.v[i].section, c.v[i].key);
            CHECK(en && !strcmp(en->value, c.v[i].value), "[%s] %s: '%s', not '%s'",
                  c.v[i].section, c.v[i].key, en ? en->value : "(none)", c.v[i].value);
        }
        conf_free(&back);
        free(buf);
        conf_free(&c);
    }

    CHECK_CASE("conf_err: origin, section, key and value, then the reason")
    {
        struct conf_entry en = {.section = "plant",
                                .key = "mass_kg",
                                .value = "-3",
                                .origin = "p.ini:7",
                                .line = 7};
        int rc = conf_err(&e, -ERANGE, &en, "must be above %d", 0);
        CHECK(rc == -ERANGE && starts(e.msg, "p.ini:7") && strstr(e.msg, "plant") &&
                  strstr(e.msg, "mass_kg") && strstr(e.msg, "-3") &&
                  strstr(e.msg, "must be above 0"),
              "rc %d: %s", rc, e.msg);
        CHECK(conf_err(NULL, -EINVAL, &en, "x") == -EINVAL, "a NULL e still returns the code");
    }

    unit_rm_rf(dir, "test_conf");
    return check_done();
}
