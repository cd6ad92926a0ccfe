/* json: reading numbers and booleans out of the flat JSON files the bench writes
 * (summary.json, doctor.json) in tests. Header-only. */
#ifndef HIL_TESTS_JSON_H
#define HIL_TESTS_JSON_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The value of "key" in the file at path: a number, 1/0 for true/false, NAN for null or
 * absent. */
static inline double json_num(const char *path, const char *key)
{
    char buf[65536];
    FILE *f = fopen(path, "r");
    if (!f)
        return NAN;
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = 0;
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\": ", key);
    const char *p = strstr(buf, pat);
    if (!p)
        return NAN;
    p += strlen(pat);
    if (!strncmp(p, "true", 4))
        return 1;
    if (!strncmp(p, "false", 5))
        return 0;
    if (!strncmp(p, "null", 4))
        return NAN;
    return strtod(p, NULL);
}

#endif
