#include "hil/lcncconf.h"

#include <ctype.h>
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Entries whose value names a file LinuxCNC reads, and whether a bare name is one
 * (copied beside the INI) or the value is a list of directories. */
static const struct {
    const char *section, *key;
    bool file, dirs;
} paths[] = {
    {"HAL", "HALFILE", true, false},      {"HAL", "POSTGUI_HALFILE", true, false},
    {"HAL", "SHUTDOWN", true, false},     {"EMCIO", "TOOL_TABLE", true, false},
    {"RS274NGC", "SUBROUTINE_PATH", false, true},
    {"RS274NGC", "USER_M_PATH", false, true},
};

static int entry(struct lcncconf *c, const char *section, const char *key, const char *why,
                 const char *value, bool append)
{
    if (c->n == LCNCCONF_MAX)
        return -ENOSPC;
    struct lcncconf_entry *en = &c->e[c->n];
    if (strlen(section) >= sizeof en->section || strlen(key) >= sizeof en->key ||
        strlen(value) >= sizeof en->value)
        return -ENAMETOOLONG;
    memset(en, 0, sizeof *en);
    snprintf(en->section, sizeof en->section, "%s", section);
    snprintf(en->key, sizeof en->key, "%s", key);
    snprintf(en->value, sizeof en->value, "%s", value);
    snprintf(en->why, sizeof en->why, "%s", why);
    en->append = append;
    /* A later set of the same key wins: the earlier one is never written. */
    for (int i = 0; i < c->n && !append; i++)
        if (!c->e[i].append && !strcmp(c->e[i].section, section) && !strcmp(c->e[i].key, key))
            c->e[i].done = true;
    c->n++;
    return 0;
}

int lcncconf_set(struct lcncconf *c, const char *section, const char *key, const char *why,
                 const char *fmt, ...)
{
    char v[sizeof c->e[0].value + 1];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(v, sizeof v, fmt, ap);
    va_end(ap);
    if (n < 0 || (size_t)n >= sizeof v - 1)
        return -ENAMETOOLONG;
    return entry(c, section, key, why, v, false);
}

int lcncconf_add(struct lcncconf *c, const char *section, const char *key, const char *why,
                 const char *value)
{
    return entry(c, section, key, why, value, true);
}

/* A growable string. */
struct buf {
    char *s;
    size_t len, cap;
    bool bad;
};

static void emit(struct buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void emit(struct buf *b, const char *fmt, ...)
{
    for (;;) {
        va_list ap;
        va_start(ap, fmt);
        int n = b->bad ? 0 : vsnprintf(b->s + b->len, b->cap - b->len, fmt, ap);
        va_end(ap);
        if (b->bad || n < 0) {
            b->bad = true;
            return;
        }
        if ((size_t)n < b->cap - b->len) {
            b->len += (size_t)n;
            return;
        }
        size_t cap = 2 * b->cap + (size_t)n + 1;
        char *s = realloc(b->s, cap);
        if (!s) {
            b->bad = true;
            return;
        }
        b->s = s;
        b->cap = cap;
    }
}

static void trim_into(char *out, size_t len, const char *s, size_t n)
{
    while (n && isspace((unsigned char)*s))
        s++, n--;
    while (n && isspace((unsigned char)s[n - 1]))
        n--;
    snprintf(out, len, "%.*s", (int)n, s);
}

/* One line: a section header (*sec set), an entry (key and value set), or other. */
enum { LINE_OTHER, LINE_SECTION, LINE_ENTRY };
static int parse_line(const char *p, size_t n, char *sec, size_t seclen, char *key,
                      size_t keylen, char *val, size_t vallen)
{
    char t[1100];
    trim_into(t, sizeof t, p, n);
    if (t[0] == '[') {
        char *e = strchr(t, ']');
        if (!e)
            return LINE_OTHER;
        *e = 0;
        snprintf(sec, seclen, "%.63s", t + 1);
        return LINE_SECTION;
    }
    if (t[0] == '#' || t[0] == ';')
        return LINE_OTHER;
    char *eq = strchr(t, '=');
    if (!eq)
        return LINE_OTHER;
    trim_into(key, keylen, t, (size_t)(eq - t));
    trim_into(val, vallen, eq + 1, strlen(eq + 1));
    return LINE_ENTRY;
}

/* The value of a path entry as the copy needs it (see the header). */
static void fix_path(const char *section, const char *key, const char *val, const char *srcdir,
                     char *out, size_t len)
{
    snprintf(out, len, "%s", val);
    for (size_t i = 0; i < sizeof paths / sizeof paths[0]; i++) {
        if (strcmp(paths[i].section, section) || strcmp(paths[i].key, key))
            continue;
        if (paths[i].dirs) {
            /* A ':' separated list of directories. */
            size_t o = 0;
            out[0] = 0;
            const char *p = val;
            while (*p && o < len) {
                const char *end = strchr(p, ':');
                size_t n = end ? (size_t)(end - p) : strlen(p);
                o += (size_t)snprintf(out + o, len - o, "%s%s%s%.*s", o ? ":" : "",
                                      n && p[0] != '/' ? srcdir : "", n && p[0] != '/' ? "/" : "",
                                      (int)n, p);
                p += n + (end ? 1 : 0);
            }
            return;
        }
        if (val[0] && val[0] != '/' && strncmp(val, "LIB:", 4) && strchr(val, '/'))
            snprintf(out, len, "%s/%s", srcdir, val);
        return;
    }
}

char *lcncconf_rewrite(const char *text, struct lcncconf *c, const char *srcdir,
                       struct hb_err *e)
{
    struct buf b = {malloc(strlen(text) + 4096), 0, strlen(text) + 4096, false};
    if (!b.s) {
        hb_err_set(e, -ENOMEM, "out of memory");
        return NULL;
    }
    b.s[0] = 0;
    char cur[64] = "";
    bool skip = false;
    const char *p = text;
    while (*p) {
        const char *nl = strchr(p, '\n');
        size_t n = nl ? (size_t)(nl - p) : strlen(p);
        char sec[64], key[64], val[700];
        int kind = parse_line(p, n, sec, sizeof sec, key, sizeof key, val, sizeof val);
        if (kind == LINE_SECTION) {
            /* What the section we leave lacked goes at its end; nothing is written into
             * the dropped [HILBENCH]. */
            for (int i = 0; i < c->n && !skip; i++)
                if (!c->e[i].done && !strcmp(c->e[i].section, cur)) {
                    emit(&b, "%s = %s\n# (%s)\n", c->e[i].key, c->e[i].value, c->e[i].why);
                    c->e[i].done = true;
                }
            snprintf(cur, sizeof cur, "%s", sec);
            skip = !strcmp(cur, "HILBENCH");
        }
        if (skip) {
            p += n + (nl ? 1 : 0);
            continue;
        }
        bool replaced = false;
        if (kind == LINE_ENTRY) {
            /* The first line of a set key gets the value (of the entry that won: the
             * ones it overrode are done already); its later lines stay as they are. */
            for (int i = 0; i < c->n && !replaced; i++) {
                struct lcncconf_entry *en = &c->e[i];
                if (en->append || en->done || strcmp(en->section, cur) || strcmp(en->key, key))
                    continue;
                emit(&b, "%s = %s\n# (%s)\n", en->key, en->value, en->why);
                en->done = true;
                replaced = true;
            }
            if (!replaced) {
                char fixed[1400];
                fix_path(cur, key, val, srcdir, fixed, sizeof fixed);
                if (strcmp(fixed, val)) {
                    emit(&b, "%s = %s\n# (relative to %s)\n", key, fixed, srcdir);
                    replaced = true;
                }
            }
        }
        if (!replaced)
            emit(&b, "%.*s\n", (int)n, p);
        p += n + (nl ? 1 : 0);
    }
    for (int i = 0; i < c->n && !skip; i++)
        if (!c->e[i].done && !strcmp(c->e[i].section, cur)) {
            emit(&b, "%s = %s\n# (%s)\n", c->e[i].key, c->e[i].value, c->e[i].why);
            c->e[i].done = true;
        }
    /* Sections the file does not have, [HILBENCH] last. */
    for (int pass = 0; pass < 2; pass++)
        for (int i = 0; i < c->n; i++) {
            if (c->e[i].done || (pass == 0) == !strcmp(c->e[i].section, "HILBENCH"))
                continue;
            emit(&b, "\n[%s]\n", c->e[i].section);
            for (int j = i; j < c->n; j++)
                if (!c->e[j].done && !strcmp(c->e[j].section, c->e[i].section)) {
                    emit(&b, "%s = %s\n# (%s)\n", c->e[j].key, c->e[j].value, c->e[j].why);
                    c->e[j].done = true;
                }
        }
    if (b.bad) {
        free(b.s);
        hb_err_set(e, -ENOMEM, "out of memory");
        return NULL;
    }
    return b.s;
}

/* fn(arg, section, key, value) for every entry of text, in order; stops at a
 * non-zero return and passes it on. */
static int each_entry(const char *text,
                      int (*fn)(void *arg, const char *section, const char *key, const char *val),
                      void *arg)
{
    char cur[64] = "";
    const char *p = text;
    while (*p) {
        const char *nl = strchr(p, '\n');
        size_t n = nl ? (size_t)(nl - p) : strlen(p);
        char sec[64], key[64], val[700];
        int kind = parse_line(p, n, sec, sizeof sec, key, sizeof key, val, sizeof val);
        if (kind == LINE_SECTION)
            snprintf(cur, sizeof cur, "%s", sec);
        else if (kind == LINE_ENTRY) {
            int rc = fn(arg, cur, key, val);
            if (rc)
                return rc;
        }
        p += n + (nl ? 1 : 0);
    }
    return 0;
}

struct get_arg {
    const char *section, *key;
    char *out;
    size_t len;
};

static int get_one(void *arg, const char *section, const char *key, const char *val)
{
    struct get_arg *g = arg;
    if (strcmp(section, g->section) || strcmp(key, g->key))
        return 0;
    snprintf(g->out, g->len, "%s", val);
    return 1;
}

void lcncconf_get(const char *text, const char *section, const char *key, char *out, size_t len)
{
    out[0] = 0;
    struct get_arg g = {section, key, out, len};
    each_entry(text, get_one, &g);
}

struct files_arg {
    int (*fn)(void *arg, const char *section, const char *key, const char *name);
    void *arg;
};

static int file_one(void *arg, const char *section, const char *key, const char *val)
{
    struct files_arg *f = arg;
    if (!val[0] || strchr(val, '/') || !strncmp(val, "LIB:", 4))
        return 0;
    for (size_t i = 0; i < sizeof paths / sizeof paths[0]; i++)
        if (paths[i].file && !strcmp(paths[i].section, section) && !strcmp(paths[i].key, key)) {
            int rc = f->fn(f->arg, section, key, val);
            if (rc < 0)
                return rc;
        }
    return 0;
}

int lcncconf_files(const char *text, int (*fn)(void *arg, const char *section, const char *key,
                                               const char *name),
                   void *arg)
{
    struct files_arg f = {fn, arg};
    return each_entry(text, file_one, &f);
}
