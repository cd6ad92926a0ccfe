/* cliopt: a command's options from one table, so that every command of the bench
 * (hil's, the tools') takes them alike: GNU long options with their short letters
 * (getopt_long), --help and -h print the usage on stdout, and a bad option, a missing
 * value or a value the table refuses prints the reason and the usage on stderr.
 *
 * An entry binds an option to where it goes: a flag to a bool, a string to a const
 * char *, or anything else to a function that takes the value (and may refuse it).
 *
 *     const char *out = NULL;
 *     bool partial = false;
 *     const struct cliopt opts[] = {{"out", 'o', CLIOPT_STR, &out, NULL, NULL},
 *                                   {"partial", 'P', CLIOPT_FLAG, &partial, NULL, NULL},
 *                                   {0}};
 *     int first = cliopt_parse("hil replay", argc, argv, opts, usage);
 *     if (first < 0)
 *         return first == CLIOPT_HELP ? 0 : 1;
 *     // argv[first ..] are the operands
 */
#ifndef HIL_COMMON_CLIOPT_H
#define HIL_COMMON_CLIOPT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

enum cliopt_kind {
    CLIOPT_FLAG = 1, /* dst: bool *, set to true */
    CLIOPT_STR,      /* dst: const char **, the value (argv's) */
    CLIOPT_CALL,     /* call(arg, value, err, errlen): 0, or negative with err filled */
    CLIOPT_CALL_OPT, /* the same with an optional value (--name=value): NULL when none */
};

struct cliopt {
    const char *name; /* --name */
    char letter;      /* -x (0: a long option only); unique in the table */
    enum cliopt_kind kind;
    void *dst;
    int (*call)(void *arg, const char *value, char *err, size_t errlen);
    void *arg;
};

/* What cliopt_parse returns instead of the first operand's index. */
enum { CLIOPT_HELP = -1, CLIOPT_BAD = -2 };

/* Parses argv[1 ..] by opts (ended by an entry with no name) for command cmd (its name
 * in messages: "hil replay"). Returns the index of the first operand, CLIOPT_HELP
 * (the usage went to stdout: exit 0) or CLIOPT_BAD (the reason and the usage went to
 * stderr: exit 1). At most 32 options. */
int cliopt_parse(const char *cmd, int argc, char **argv, const struct cliopt *opts,
                 void (*usage)(FILE *));

/* A CLIOPT_CALL for a whole number into the int at arg. */
int cliopt_int(void *arg, const char *value, char *err, size_t errlen);

/* A CLIOPT_CALL for a whole number lo .. hi into *dst ("expected lo to hi"). */
struct cliopt_range {
    int *dst;
    int lo, hi;
};
int cliopt_int_in(void *range, const char *value, char *err, size_t errlen);

/* A CLIOPT_CALL that keeps each value of a repeated option in order, up to max of
 * them ("at most max"); v holds max entries. */
struct cliopt_list {
    char **v;
    int n, max;
};
int cliopt_append(void *list, const char *value, char *err, size_t errlen);

#endif
