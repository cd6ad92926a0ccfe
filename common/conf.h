/* conf: INI files (params, scenarios) that remember where every value came from.
 *
 * A file is read whole with inih into a list of (section, key, value, origin)
 * entries; `--set section.key=value` overrides are applied on top. Typed getters
 * then consume the keys they know; whatever is left unconsumed is an unknown key,
 * reported with its file and line. Every error message starts with the origin of
 * the offending value ("scenarios/x.ini:12" or "--set"), names the key, the value
 * and what would be right.
 *
 *     struct conf c;
 *     if (conf_load(&c, "scenario.ini", &e) < 0) die(e.msg);
 *     double hz = 10000;
 *     if (conf_double(&c, "bench", "frame_hz", &hz, &e) < 0) die(e.msg);
 *     if (conf_unused(&c, &e) < 0) die(e.msg);   // unknown keys
 *     conf_free(&c);
 *
 * Not thread-safe; used at start-up only.
 */
#ifndef HIL_COMMON_CONF_H
#define HIL_COMMON_CONF_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "common/err.h"

struct conf_entry {
    char section[64];
    char key[64];
    char value[256];
    char origin[300]; /* "path:line" or "--set" */
    int line;         /* 0 for --set */
    bool used;
};

struct conf {
    char path[256]; /* file loaded, "" when built from scratch */
    char dir[256];  /* its directory, for resolving relative paths */
    struct conf_entry *v;
    size_t n, cap;
};

/* Loads path, which must be a regular file of at most INFILE_MAX_INI bytes
 * (common/infile.h) with at least one key. Returns 0, -ENOENT or another errno
 * (cannot open), -EISDIR/-EINVAL/-EFBIG (a directory, a device, too large), -EINVAL
 * (syntax error, duplicate key, line too long, no key at all), -EIO, -ENOMEM. */
int conf_load(struct conf *c, const char *path, struct hb_err *e);

/* An empty conf (no file); entries come from conf_put/conf_set. */
void conf_init(struct conf *c);

/* Applies "section.key=value" (the section may contain dots; the key is what
 * follows the last dot). Replaces an existing entry or adds one, origin "--set".
 * Returns 0 or -EINVAL for a malformed argument. */
int conf_set(struct conf *c, const char *assignment, struct hb_err *e);

/* Adds or replaces one entry with the given origin. Returns 0 or -ENOMEM. */
int conf_put(struct conf *c, const char *section, const char *key, const char *value,
             const char *origin);

/* The entry for section/key or NULL; marks it used. */
const struct conf_entry *conf_find(struct conf *c, const char *section, const char *key);

/* Typed getters: return 1 when the key is present (*out set), 0 when absent
 * (*out untouched), negative errno (message in e) when the value is malformed. */
int conf_double(struct conf *c, const char *section, const char *key, double *out,
                struct hb_err *e);
int conf_int(struct conf *c, const char *section, const char *key, long *out,
             struct hb_err *e);
int conf_bool(struct conf *c, const char *section, const char *key, bool *out,
              struct hb_err *e);
int conf_str(struct conf *c, const char *section, const char *key, char *out, size_t outlen,
             struct hb_err *e);
/* choices is a NULL-terminated list; *out is set to the index of the match. */
int conf_enum(struct conf *c, const char *section, const char *key, const char *const *choices,
              int *out, struct hb_err *e);

/* Resolves a path value relative to the directory of the file it came from
 * (values from --set are relative to the current directory). */
void conf_path(const struct conf *c, const struct conf_entry *en, char *out, size_t outlen);

/* -EINVAL naming the first entry no getter consumed ("unknown key"), or 0. */
int conf_unused(const struct conf *c, struct hb_err *e);

/* Number of distinct sections whose name starts with prefix, their names copied
 * into names[] (at most max) in file order. */
size_t conf_sections(const struct conf *c, const char *prefix, char (*names)[64], size_t max);

/* Writes every entry as INI, grouped by section in order of first appearance,
 * each line commented with its origin. Returns 0 or -EIO. */
int conf_write(const struct conf *c, FILE *f);

/* Formats "origin: [section] key = 'value': " followed by fmt into e; returns code.
 * For getters outside this module that validate a value they consumed. */
int conf_err(struct hb_err *e, int code, const struct conf_entry *en, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

void conf_free(struct conf *c);

#endif
