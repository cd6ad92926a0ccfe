#include "scope/json.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int grow(struct jbuf *b, size_t need)
{
    if (b->oom)
        return -ENOMEM;
    if (b->n + need + 1 <= b->cap)
        return 0;
    size_t cap = b->cap ? b->cap : 1024;
    while (cap < b->n + need + 1)
        cap *= 2;
    char *p = realloc(b->p, cap);
    if (!p) {
        b->oom = true;
        return -ENOMEM;
    }
    b->p = p;
    b->cap = cap;
    return 0;
}

int jbuf_printf(struct jbuf *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    if (n < 0 || grow(b, (size_t)n) < 0)
        return -ENOMEM;
    va_start(ap, fmt);
    vsnprintf(b->p + b->n, b->cap - b->n, fmt, ap);
    va_end(ap);
    b->n += (size_t)n;
    return 0;
}

int jbuf_str(struct jbuf *b, const char *s, size_t max)
{
    size_t len = strnlen(s, max);
    if (grow(b, 6 * len + 2) < 0)
        return -ENOMEM;
    char *o = b->p + b->n;
    *o++ = '"';
    for (size_t i = 0; i < len; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c == '"' || c == '\\') {
            *o++ = '\\';
            *o++ = (char)c;
        } else if (c < 0x20) {
            o += sprintf(o, "\\u%04x", c);
        } else {
            *o++ = (char)c;
        }
    }
    *o++ = '"';
    *o = 0;
    b->n = (size_t)(o - b->p);
    return 0;
}

int jbuf_num(struct jbuf *b, double v, int digits)
{
    if (!isfinite(v))
        return jbuf_printf(b, "null");
    return jbuf_printf(b, "%.*g", digits, v);
}

void jbuf_reset(struct jbuf *b)
{
    b->n = 0;
    b->oom = false;
    if (b->p)
        b->p[0] = 0;
}

void jbuf_free(struct jbuf *b)
{
    free(b->p);
    memset(b, 0, sizeof *b);
}

static const char *ws(const char *s, const char *end)
{
    while (s < end && (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r'))
        s++;
    return s;
}

/* A JSON string at s into out (cap bytes); returns the position after it or NULL. Only
 * the escapes a page sends for plain text (\" \\ \/ \n \t); \u is refused. */
static const char *string(const char *s, const char *end, char *out, size_t cap)
{
    if (s >= end || *s != '"')
        return NULL;
    size_t n = 0;
    for (s++; s < end && *s != '"'; s++) {
        char c = *s;
        if (c == '\\') {
            if (++s >= end)
                return NULL;
            c = *s == 'n' ? '\n' : *s == 't' ? '\t' : *s == '"' || *s == '\\' || *s == '/' ? *s : 0;
            if (!c)
                return NULL;
        }
        if (n + 1 >= cap)
            return NULL;
        out[n++] = c;
    }
    if (s >= end)
        return NULL;
    out[n] = 0;
    return s + 1;
}

int jflat_parse(struct jflat *o, const char *s, size_t len)
{
    memset(o, 0, sizeof *o);
    const char *end = s + len;
    s = ws(s, end);
    if (s >= end || *s++ != '{')
        return -EINVAL;
    s = ws(s, end);
    if (s < end && *s == '}')
        return ws(s + 1, end) == end ? 0 : -EINVAL;
    for (;;) {
        if (o->n == JFLAT_MAX)
            return -EINVAL;
        s = string(ws(s, end), end, o->v[o->n].key, sizeof o->v[o->n].key);
        if (!s)
            return -EINVAL;
        s = ws(s, end);
        if (s >= end || *s++ != ':')
            return -EINVAL;
        s = ws(s, end);
        if (s < end && *s == '"') {
            s = string(s, end, o->v[o->n].str, sizeof o->v[o->n].str);
            if (!s)
                return -EINVAL;
            o->v[o->n].is_str = true;
        } else {
            size_t n = 0;
            while (s < end && *s != ',' && *s != '}' && *s != ' ' && *s != '\n') {
                if (*s == '{' || *s == '[' || *s == '"' || n + 1 >= sizeof o->v[o->n].str)
                    return -EINVAL;
                o->v[o->n].str[n++] = *s++;
            }
            if (!n)
                return -EINVAL;
            o->v[o->n].str[n] = 0;
        }
        o->n++;
        s = ws(s, end);
        if (s < end && *s == ',') {
            s++;
            continue;
        }
        if (s < end && *s == '}')
            return ws(s + 1, end) == end ? 0 : -EINVAL;
        return -EINVAL;
    }
}

static int find(const struct jflat *o, const char *key)
{
    for (int i = 0; i < o->n; i++)
        if (!strcmp(o->v[i].key, key))
            return i;
    return -1;
}

const char *jflat_str(const struct jflat *o, const char *key)
{
    int i = find(o, key);
    return i >= 0 && o->v[i].is_str ? o->v[i].str : NULL;
}

int jflat_num(const struct jflat *o, const char *key, double *v)
{
    int i = find(o, key);
    if (i < 0)
        return -ENOENT;
    if (o->v[i].is_str)
        return -EINVAL;
    char *e;
    double d = strtod(o->v[i].str, &e);
    if (*e || !isfinite(d))
        return -EINVAL;
    *v = d;
    return 0;
}

int jflat_bool(const struct jflat *o, const char *key, bool *v)
{
    int i = find(o, key);
    if (i < 0)
        return -ENOENT;
    if (o->v[i].is_str || (strcmp(o->v[i].str, "true") && strcmp(o->v[i].str, "false")))
        return -EINVAL;
    *v = !strcmp(o->v[i].str, "true");
    return 0;
}
