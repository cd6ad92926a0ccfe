/* json: the little JSON hil scope needs: a growing output buffer with printf, string
 * escaping, and a reader for the flat objects the page sends ({"t":"fault","kind":
 * "delay","on":true,"value":2.5}). No allocation beyond the buffer; nothing is printed.
 *
 *     struct jbuf b = {0};
 *     jbuf_printf(&b, "{\"text\":");  jbuf_str(&b, ev_text);  jbuf_printf(&b, "}");
 *     ... b.p, b.n ...
 *     jbuf_free(&b);
 *
 *     struct jflat o;
 *     if (jflat_parse(&o, msg, len) == 0) { const char *k = jflat_str(&o, "kind"); ... }
 */
#ifndef HIL_SCOPE_JSON_H
#define HIL_SCOPE_JSON_H

#include <stdbool.h>
#include <stddef.h>

struct jbuf {
    char *p;
    size_t n, cap;
    bool oom; /* an allocation failed: the content is cut short */
};

/* Appends (printf). Returns 0 or -ENOMEM (oom set). */
int jbuf_printf(struct jbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Appends s as a JSON string, quoted and escaped; at most max bytes of s (up to a NUL). */
int jbuf_str(struct jbuf *b, const char *s, size_t max);

/* Appends a number: %.*g with digits, or null when it is not finite. */
int jbuf_num(struct jbuf *b, double v, int digits);

void jbuf_reset(struct jbuf *b);
void jbuf_free(struct jbuf *b);

/* A flat object: string, number, true/false/null values; nested values are refused. */
#define JFLAT_MAX 16
struct jflat {
    int n;
    struct {
        char key[32];
        char str[128]; /* the string, or the number's or literal's text */
        bool is_str;
    } v[JFLAT_MAX];
};

/* Returns 0, or -EINVAL (not a flat object, a key or string too long, too many keys). */
int jflat_parse(struct jflat *o, const char *s, size_t len);

/* The value of key as a string (NULL when absent or not a string). */
const char *jflat_str(const struct jflat *o, const char *key);

/* The value of key as a number: 0 with *v, or -ENOENT (absent) or -EINVAL (not one). */
int jflat_num(const struct jflat *o, const char *key, double *v);

/* The value of key as a boolean: 0 with *v, or -ENOENT or -EINVAL. */
int jflat_bool(const struct jflat *o, const char *key, bool *v);

#endif
