/* json: reading numbers and booleans out of the JSON files the bench writes
 * (summary.json, replay.json, sweep.json, doctor.json) in tests, benchmarks and tools,
 * with jansson (the library the bench writes them with; a file it cannot parse is not
 * JSON). Header-only; link with -ljansson (LIBS_JSON). */
#ifndef HIL_HARNESS_JSON_H
#define HIL_HARNESS_JSON_H

#include <jansson.h>
#include <math.h>

/* The value of the top-level "key" in the file at path: a number, 1/0 for true/false,
 * NAN for null, absent, another type, or a file that is not valid JSON. */
static inline double json_num(const char *path, const char *key)
{
    json_error_t err;
    json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &err);
    if (!root)
        return NAN;
    const json_t *v = json_object_get(root, key);
    double r = NAN;
    if (json_is_number(v))
        r = json_number_value(v);
    else if (json_is_boolean(v))
        r = json_is_true(v) ? 1 : 0;
    json_decref(root);
    return r;
}

#endif
