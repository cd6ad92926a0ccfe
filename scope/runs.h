/* runs: the run directories under a folder, for hil scope's runs page, and the files in
 * them the page may fetch.
 *
 * A run directory is one with run.lcm or summary.json (hil run), sweep.json (hil sweep),
 * doctor.json (hil doctor) or a CSV (measured data, hil log export), found up to RUNS_DEPTH levels below the folder (a sweep's
 * runs are one level below it). Hidden names (starting with '.') are skipped. Every
 * path the page sends back is checked by runs_resolve: relative, no "..", no hidden
 * component, and still under the folder after symbolic links are resolved.
 *
 *     struct jbuf b = {0};
 *     if (runs_list("runs", &b, &e) == 0) ... b.p is [{"path":"default","kind":"run",...}]
 *     char path[PATH_MAX];
 *     if (runs_resolve("runs", "default/position.png", path, sizeof path) == 0) serve(path);
 */
#ifndef HIL_SCOPE_RUNS_H
#define HIL_SCOPE_RUNS_H

#include <stddef.h>

#include "common/err.h"
#include "scope/json.h"

#define RUNS_DEPTH 3
#define RUNS_MAX 1000    /* directories listed at most */
#define RUNS_FILES 64    /* files listed per directory at most */
#define RUNS_JSON_MAX 65536 /* a summary.json, doctor.json or sweep.json embedded at most */

/* Appends a JSON array to out: per run directory, sorted by path,
 *   {"path": relative to root, "kinds": ["run","doctor","sweep","data"] (those it is),
 *    "mtime": seconds, "files": [names of its .png .json .csv .lcm .ini .txt .log files],
 *    "summary": summary.json, "doctor": doctor.json, "sweep": sweep.json (when present
 *    and no larger than RUNS_JSON_MAX)}.
 * Returns 0, or -ENOENT (root does not exist: message) or -ENOMEM. */
int runs_list(const char *root, struct jbuf *out, struct hb_err *e);

/* The file rel names under root, in out. Returns 0, -EINVAL (a path the page may not
 * ask for), -ENOENT (no such file), or -ENAMETOOLONG. */
int runs_resolve(const char *root, const char *rel, char *out, size_t len);

/* The content type for a file name (NULL: not one the scope serves). */
const char *runs_mime(const char *name);

#endif
