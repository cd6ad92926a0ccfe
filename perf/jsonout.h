/* jsonout: the benchmarks' JSON files, written with jansson. Header-only; link with
 * -ljansson (LIBS_JSON).
 *
 *     json_t *o = json_object();
 *     bench_json_num(o, "ring_p50_ns", p50);       // NaN or inf: null, not "nan"
 *     bench_json_write(o, "build/bench/ring.json"); // and on stdout; frees o
 */
#ifndef HIL_PERF_JSONOUT_H
#define HIL_PERF_JSONOUT_H

#include <jansson.h>
#include <math.h>
#include <stdio.h>

static inline void bench_json_num(json_t *o, const char *key, double v)
{
    json_object_set_new(o, key, isfinite(v) ? json_real(v) : json_null());
}

/* Writes o to path (when not NULL) and to stdout, indented, keys in insertion order,
 * 6 significant digits; releases o. Returns 0, or -1 when path cannot be written. */
static inline int bench_json_write(json_t *o, const char *path)
{
    size_t flags = JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(6);
    int rc = path ? json_dump_file(o, path, flags) : 0;
    json_dumpf(o, stdout, flags);
    fputc('\n', stdout);
    json_decref(o);
    return rc < 0 ? -1 : 0;
}

#endif
