#include "common/conf.h"

#include <errno.h>
#include <ini.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "common/infile.h"

/* inih's handler is not told the line number (Debian builds it without
 * INI_HANDLER_LINENO), so the reader counts lines: inih calls the handler
 * right after reading the line that holds the value. */
/* ini.c's MAX_SECTION (not exported by ini.h). */
#define INIH_MAX_SECTION 50

struct reader {
    FILE *f;
    int line;
    bool too_long;
    int too_long_line;
};

struct parse {
    struct conf *c;
    struct reader *r;
    struct hb_err *e;
    int rc;
    int rc_line; /* the line of rc's error */
};

static char *read_line(char *str, int num, void *stream)
{
    struct reader *r = stream;
    char *s = fgets(str, num, r->f);
    if (!s)
        return NULL;
    r->line++;
    size_t n = strlen(s);
    if (n == (size_t)num - 1 && s[n - 1] != '\n' && !feof(r->f) && !r->too_long) {
        r->too_long = true;
        r->too_long_line = r->line;
    }
    return s;
}

void conf_init(struct conf *c)
{
    memset(c, 0, sizeof *c);
}

static struct conf_entry *lookup(const struct conf *c, const char *section, const char *key)
{
    for (size_t i = 0; i < c->n; i++)
        if (!strcmp(c->v[i].section, section) && !strcmp(c->v[i].key, key))
            return &c->v[i];
    return NULL;
}

static int append(struct conf *c, const char *section, const char *key, const char *value,
                  const char *origin, int line)
{
    if (c->n == c->cap) {
        size_t cap = c->cap ? 2 * c->cap : 64;
        struct conf_entry *v = realloc(c->v, cap * sizeof *v);
        if (!v)
            return -ENOMEM;
        c->v = v;
        c->cap = cap;
    }
    struct conf_entry *en = &c->v[c->n++];
    memset(en, 0, sizeof *en);
    snprintf(en->section, sizeof en->section, "%s", section);
    snprintf(en->key, sizeof en->key, "%s", key);
    snprintf(en->value, sizeof en->value, "%s", value);
    snprintf(en->origin, sizeof en->origin, "%s", origin);
    en->line = line;
    return 0;
}

static int on_entry(void *user, const char *section, const char *name, const char *value)
{
    struct parse *p = user;
    /* inih goes on after an error: the first one is kept, the line to fix first. */
    if (p->rc < 0)
        return 0;
    p->rc_line = p->r->line;
    char origin[300];
    snprintf(origin, sizeof origin, "%s:%d", p->c->path, p->r->line);
    if (strlen(section) >= 64 || strlen(name) >= 64 || strlen(value) >= 256) {
        p->rc = hb_err_set(p->e, -EINVAL, "%s: section, key or value too long", origin);
        return 0;
    }
    /* inih copies a section name into a buffer of INIH_MAX_SECTION bytes and cuts what
     * does not fit, without a word: a name that fills it may be a cut one. */
    if (strlen(section) >= INIH_MAX_SECTION - 1) {
        p->rc = hb_err_set(p->e, -EINVAL,
                            "%s: section name [%s...] too long (at most %d characters)", origin,
                            section, INIH_MAX_SECTION - 2);
        return 0;
    }
    if (!section[0]) {
        p->rc = hb_err_set(p->e, -EINVAL, "%s: key '%s' outside any [section]", origin, name);
        return 0;
    }
    if (!name[0]) {
        p->rc = hb_err_set(p->e, -EINVAL, "%s: no key before the '=' (expected key = value)",
                            origin);
        return 0;
    }
    const struct conf_entry *old = lookup(p->c, section, name);
    if (old) {
        p->rc = hb_err_set(p->e, -EINVAL, "%s: duplicate key '%s' in [%s] (first set at %s)",
                            origin, name, section, old->origin);
        return 0;
    }
    int rc = append(p->c, section, name, value, origin, p->r->line);
    if (rc < 0) {
        p->rc = hb_err_set(p->e, rc, "%s: out of memory", origin);
        return 0;
    }
    return 1;
}

int conf_load(struct conf *c, const char *path, struct hb_err *e)
{
    conf_init(c);
    snprintf(c->path, sizeof c->path, "%s", path);
    const char *slash = strrchr(path, '/');
    if (slash)
        snprintf(c->dir, sizeof c->dir, "%.*s", (int)(slash - path), path);
    else
        snprintf(c->dir, sizeof c->dir, ".");

    /* A directory or /dev/zero would read as an empty file, or never end. */
    struct reader r = {0};
    int rc = infile_open(&r.f, path, INFILE_MAX_INI, NULL, e);
    if (rc < 0)
        return rc;
    struct parse p = {.c = c, .r = &r, .e = e};
    int line = ini_parse_stream(read_line, &r, on_entry, &p);
    bool read_error = ferror(r.f);
    fclose(r.f);
    if (r.too_long) {
        conf_free(c);
        return hb_err_set(e, -EINVAL, "%s:%d: line too long (at most %d characters)", path,
                           r.too_long_line, INI_MAX_LINE - 2);
    }
    if (p.rc < 0 && (line <= 0 || p.rc_line <= line)) {
        conf_free(c);
        return p.rc;
    }
    if (line < 0 || read_error) {
        conf_free(c);
        return hb_err_set(e, -EIO, "%s: read error", path);
    }
    if (line != 0) {
        conf_free(c);
        return hb_err_set(e, -EINVAL,
                           "%s:%d: syntax error (expected [section], key = value, or a "
                           "comment starting with ; or #)",
                           path, line);
    }
    /* An empty file (or one of comments only) would silently mean "all defaults". */
    if (c->n == 0) {
        conf_free(c);
        return hb_err_set(e, -EINVAL, "%s: no settings in it (an empty file?)", path);
    }
    return 0;
}

int conf_put(struct conf *c, const char *section, const char *key, const char *value,
             const char *origin)
{
    struct conf_entry *en = lookup(c, section, key);
    if (!en)
        return append(c, section, key, value, origin, 0);
    snprintf(en->value, sizeof en->value, "%s", value);
    snprintf(en->origin, sizeof en->origin, "%s", origin);
    en->line = 0;
    return 0;
}

int conf_set(struct conf *c, const char *assignment, struct hb_err *e)
{
    const char *eq = strchr(assignment, '=');
    if (!eq)
        return hb_err_set(e, -EINVAL, "--set %s: expected section.key=value", assignment);
    char lhs[128];
    size_t n = (size_t)(eq - assignment);
    if (n >= sizeof lhs)
        return hb_err_set(e, -EINVAL, "--set %s: name too long", assignment);
    memcpy(lhs, assignment, n);
    lhs[n] = 0;
    char *dot = strrchr(lhs, '.');
    if (!dot || dot == lhs || !dot[1])
        return hb_err_set(e, -EINVAL,
                           "--set %s: expected section.key=value (e.g. bench.duration_s=2)",
                           assignment);
    *dot = 0;
    const char *value = eq + 1;
    while (*value == ' ')
        value++;
    if (strlen(lhs) >= 64 || strlen(dot + 1) >= 64 || strlen(value) >= 256)
        return hb_err_set(e, -EINVAL, "--set %s: too long", assignment);
    char origin[300];
    snprintf(origin, sizeof origin, "--set %.280s", assignment);
    if (conf_put(c, lhs, dot + 1, value, origin) < 0)
        return hb_err_set(e, -ENOMEM, "out of memory");
    return 0;
}

const struct conf_entry *conf_find(struct conf *c, const char *section, const char *key)
{
    struct conf_entry *en = lookup(c, section, key);
    if (en)
        en->used = true;
    return en;
}

int conf_err(struct hb_err *e, int code, const struct conf_entry *en, const char *fmt, ...)
{
    if (!e)
        return code;
    char tail[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(tail, sizeof tail, fmt, ap);
    va_end(ap);
    snprintf(e->msg, sizeof e->msg, "%.300s: [%.63s] %.63s = '%.255s': %.255s", en->origin, en->section, en->key,
             en->value, tail);
    return code;
}

int conf_double(struct conf *c, const char *section, const char *key, double *out,
                struct hb_err *e)
{
    const struct conf_entry *en = conf_find(c, section, key);
    if (!en)
        return 0;
    char *end;
    errno = 0;
    double v = strtod(en->value, &end);
    if (end == en->value || *end || errno == ERANGE || !isfinite(v))
        return conf_err(e, -EINVAL, en, "not a finite number");
    *out = v;
    return 1;
}

int conf_int(struct conf *c, const char *section, const char *key, long *out,
             struct hb_err *e)
{
    const struct conf_entry *en = conf_find(c, section, key);
    if (!en)
        return 0;
    char *end;
    errno = 0;
    long v = strtol(en->value, &end, 10);
    if (end == en->value || *end || errno == ERANGE)
        return conf_err(e, -EINVAL, en, "not an integer");
    *out = v;
    return 1;
}

int conf_bool(struct conf *c, const char *section, const char *key, bool *out,
              struct hb_err *e)
{
    static const char *const yes[] = {"on", "true", "yes", "1", NULL};
    static const char *const no[] = {"off", "false", "no", "0", NULL};
    const struct conf_entry *en = conf_find(c, section, key);
    if (!en)
        return 0;
    for (int i = 0; yes[i]; i++)
        if (!strcasecmp(en->value, yes[i])) {
            *out = true;
            return 1;
        }
    for (int i = 0; no[i]; i++)
        if (!strcasecmp(en->value, no[i])) {
            *out = false;
            return 1;
        }
    return conf_err(e, -EINVAL, en, "expected on or off");
}

int conf_str(struct conf *c, const char *section, const char *key, char *out, size_t outlen,
             struct hb_err *e)
{
    const struct conf_entry *en = conf_find(c, section, key);
    if (!en)
        return 0;
    if (strlen(en->value) >= outlen)
        return conf_err(e, -EINVAL, en, "too long (at most %zu characters)", outlen - 1);
    memcpy(out, en->value, strlen(en->value) + 1);
    return 1;
}

int conf_enum(struct conf *c, const char *section, const char *key, const char *const *choices,
              int *out, struct hb_err *e)
{
    const struct conf_entry *en = conf_find(c, section, key);
    if (!en)
        return 0;
    char list[200] = "";
    for (int i = 0; choices[i]; i++) {
        if (!strcmp(en->value, choices[i])) {
            *out = i;
            return 1;
        }
        size_t l = strlen(list);
        snprintf(list + l, sizeof list - l, "%s%s", i ? " | " : "", choices[i]);
    }
    return conf_err(e, -EINVAL, en, "expected one of %s", list);
}

void conf_path(const struct conf *c, const struct conf_entry *en, char *out, size_t outlen)
{
    if (en->value[0] == '/' || en->line == 0 || !c->dir[0])
        snprintf(out, outlen, "%s", en->value);
    else
        snprintf(out, outlen, "%s/%s", c->dir, en->value);
}

int conf_unused(const struct conf *c, struct hb_err *e)
{
    for (size_t i = 0; i < c->n; i++) {
        const struct conf_entry *en = &c->v[i];
        if (!en->used)
            return hb_err_set(e, -EINVAL, "%s: unknown key '%s' in section [%s]", en->origin,
                               en->key, en->section);
    }
    return 0;
}

size_t conf_sections(const struct conf *c, const char *prefix, char (*names)[64], size_t max)
{
    size_t n = 0, plen = strlen(prefix);
    for (size_t i = 0; i < c->n; i++) {
        const char *s = c->v[i].section;
        if (strncmp(s, prefix, plen))
            continue;
        bool seen = false;
        for (size_t j = 0; j < i && !seen; j++)
            seen = !strcmp(c->v[j].section, s);
        if (seen)
            continue;
        if (n < max)
            snprintf(names[n], 64, "%s", s);
        n++;
    }
    return n;
}

int conf_write(const struct conf *c, FILE *f)
{
    for (size_t i = 0; i < c->n; i++) {
        const char *s = c->v[i].section;
        bool seen = false;
        for (size_t j = 0; j < i && !seen; j++)
            seen = !strcmp(c->v[j].section, s);
        if (seen)
            continue;
        fprintf(f, "%s[%s]\n", i ? "\n" : "", s);
        for (size_t j = i; j < c->n; j++)
            if (!strcmp(c->v[j].section, s))
                fprintf(f, "%s = %s ; %s\n", c->v[j].key, c->v[j].value, c->v[j].origin);
    }
    return ferror(f) ? -EIO : 0;
}

void conf_free(struct conf *c)
{
    free(c->v);
    c->v = NULL;
    c->n = c->cap = 0;
}
