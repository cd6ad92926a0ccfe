/* lcncconf: the run's copy of a LinuxCNC machine configuration, as INI text
 * (hil/linuxcnc.h writes it into <run>/linuxcnc/; docs/linuxcnc.md, "What hil run
 * writes").
 *
 * The copy is the configuration's INI with entries set: a set entry replaces the
 * first line of its key in its section (the others of a key that LinuxCNC reads many
 * times, HALFILE, stay), is added at the end of its section when the file lacks it,
 * or its section is added at the end; an added entry (lcncconf_add) is one more line
 * of its key. The [HILBENCH] section of the file is dropped: the bench writes its own.
 * Every written line is followed by a comment saying where its value came from.
 *
 * The copy lives in another directory than the file, so its paths are fixed up:
 * a file LinuxCNC reads from the configuration's directory under a bare name
 * (HALFILE, POSTGUI_HALFILE, SHUTDOWN, TOOL_TABLE) is copied beside it
 * (lcncconf_files lists them), a relative path with a directory in it becomes
 * absolute against the configuration's directory, LIB: names (LinuxCNC's HAL library)
 * and absolute paths stay; SUBROUTINE_PATH and USER_M_PATH have each relative
 * directory made absolute. Pure text: no file is read or written here.
 *
 *     struct lcncconf c = {0};
 *     lcncconf_set(&c, "EMCMOT", "SERVO_PERIOD", "the bench's servo cycle", "%d", 200000);
 *     char *copy = lcncconf_rewrite(text, &c, "/path/to/config", &e);
 */
#ifndef HIL_HIL_LCNCCONF_H
#define HIL_HIL_LCNCCONF_H

#include <stdbool.h>
#include <stddef.h>

#include "common/err.h"

#define LCNCCONF_MAX 64

struct lcncconf_entry {
    char section[48], key[48], value[600];
    char why[300];  /* the comment the copy gets */
    bool append;    /* one more line of the key, not its value */
    bool done;
};

struct lcncconf {
    struct lcncconf_entry e[LCNCCONF_MAX];
    int n;
};

/* Sets [section] key (a later set of the same key wins). Returns 0, or -ENOSPC when
 * there are LCNCCONF_MAX entries, -ENAMETOOLONG for a field that does not fit. */
int lcncconf_set(struct lcncconf *c, const char *section, const char *key, const char *why,
                 const char *fmt, ...) __attribute__((format(printf, 5, 6)));

/* Adds one more line of [section] key (HALFILE). Returns as lcncconf_set. */
int lcncconf_add(struct lcncconf *c, const char *section, const char *key, const char *why,
                 const char *value);

/* The copy of text with c's entries, its paths fixed up against srcdir (an absolute
 * directory). Returns a malloc'd string, or NULL with the message in e (out of
 * memory). Marks the entries it wrote. */
char *lcncconf_rewrite(const char *text, struct lcncconf *c, const char *srcdir,
                       struct hb_err *e);

/* The first value of [section] key in text into out ("" when there is none). */
void lcncconf_get(const char *text, const char *section, const char *key, char *out,
                  size_t len);

/* For each bare file name text names for LinuxCNC to read from the configuration's
 * directory, fn(arg, section, key, name); stops at a negative return and passes it
 * on. Returns 0 or that. */
int lcncconf_files(const char *text, int (*fn)(void *arg, const char *section, const char *key,
                                               const char *name),
                   void *arg);

#endif
