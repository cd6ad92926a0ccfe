#include "common/cliopt.h"

#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#define CLIOPT_MAX 32

int cliopt_parse(const char *cmd, int argc, char **argv, const struct cliopt *opts,
                 void (*usage)(FILE *))
{
    struct option lo[CLIOPT_MAX + 2];
    char so[3 * CLIOPT_MAX + 4] = ":";
    int n = 0;
    size_t sl = 1;
    for (; opts[n].name && n < CLIOPT_MAX; n++) {
        int arg = opts[n].kind == CLIOPT_FLAG       ? no_argument
                  : opts[n].kind == CLIOPT_CALL_OPT ? optional_argument
                                                    : required_argument;
        /* An option without a letter gets a code above any char. */
        lo[n] = (struct option){opts[n].name, arg, 0, opts[n].letter ? opts[n].letter : 256 + n};
        if (opts[n].letter) {
            so[sl++] = opts[n].letter;
            if (arg != no_argument)
                so[sl++] = ':';
            if (arg == optional_argument)
                so[sl++] = ':';
        }
    }
    lo[n++] = (struct option){"help", no_argument, 0, 'h'};
    lo[n] = (struct option){0, 0, 0, 0};
    so[sl++] = 'h';
    so[sl] = 0;
    optind = 1;
    opterr = 0;
    int c, li;
    while ((c = getopt_long(argc, argv, so, lo, &li)) != -1) {
        if (c == 'h') {
            usage(stdout);
            return CLIOPT_HELP;
        }
        if (c == '?' || c == ':') {
            /* optopt is the option's code when getopt knew it, 0 for an unknown long one. */
            char what[96];
            snprintf(what, sizeof what, "%s", argv[optind - 1]);
            for (int i = 0; opts[i].name; i++)
                if (optopt && (optopt == opts[i].letter || optopt == 256 + i))
                    snprintf(what, sizeof what, "--%s", opts[i].name);
            fprintf(stderr, "%s: %s: %s\n", cmd, what,
                    c == ':' ? "needs a value" : "not an option of this command");
            usage(stderr);
            return CLIOPT_BAD;
        }
        const struct cliopt *o = NULL;
        for (int i = 0; opts[i].name && !o; i++)
            if ((opts[i].letter && c == opts[i].letter) || c == 256 + i)
                o = &opts[i];
        if (!o)
            continue;
        if (o->kind == CLIOPT_FLAG) {
            *(bool *)o->dst = true;
        } else if (o->kind == CLIOPT_STR) {
            *(const char **)o->dst = optarg;
        } else {
            char err[512] = "";
            if (o->call(o->arg, optarg, err, sizeof err) < 0) {
                fprintf(stderr, "%s: --%s%s%s: %s\n", cmd, o->name, optarg ? " " : "",
                        optarg ? optarg : "", err[0] ? err : "refused");
                return CLIOPT_BAD;
            }
        }
    }
    return optind;
}

int cliopt_int(void *dst, const char *value, char *err, size_t errlen)
{
    char *end;
    errno = 0;
    long v = strtol(value, &end, 10);
    if (!value[0] || *end || errno || v < INT_MIN || v > INT_MAX) {
        snprintf(err, errlen, "expected a whole number");
        return -EINVAL;
    }
    *(int *)dst = (int)v;
    return 0;
}

int cliopt_int_in(void *range, const char *value, char *err, size_t errlen)
{
    struct cliopt_range *r = range;
    int v;
    if (cliopt_int(&v, value, err, errlen) < 0 || v < r->lo || v > r->hi) {
        snprintf(err, errlen, "expected %d to %d", r->lo, r->hi);
        return -EINVAL;
    }
    *r->dst = v;
    return 0;
}

int cliopt_append(void *list, const char *value, char *err, size_t errlen)
{
    struct cliopt_list *l = list;
    if (l->n == l->max) {
        snprintf(err, errlen, "at most %d", l->max);
        return -E2BIG;
    }
    l->v[l->n++] = (char *)value;
    return 0;
}
