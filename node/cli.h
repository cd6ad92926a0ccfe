/* cli: the options every daemon takes, parsed the same way.
 *
 *   -i, --instance NAME    bench instance (default: hil)
 *   -s, --scenario FILE    the (resolved) scenario: hil run passes the run directory's
 *   -S, --set SEC.KEY=VAL  override a scenario key
 *   -n, --ticks N          exit after N ticks (tests)
 *   -h, --help
 *
 *     struct cli c;
 *     int rc = cli_parse(&c, argc, argv, "iod", usage_text);   // exits on --help
 *     if (rc) return rc;   // a usage error, already printed
 */
#ifndef HIL_NODE_CLI_H
#define HIL_NODE_CLI_H

#include "scenario/scenario.h"

struct cli {
    const char *instance;
    const char *scenario;
    char *sets[32];
    int nsets;
    long ticks;
};

/* A daemon's own option: --name ARG, stored into *value (NULL-terminated table). */
struct cli_opt {
    const char *name;
    const char *help; /* "  --name ARG   what it does" */
    const char **value;
};

/* Parses the common options and the daemon's own (may be NULL); prints usage (what:
 * the daemon's own paragraph) for --help and exits 0. Returns 0, or 1 after printing a
 * usage error. */
int cli_parse(struct cli *c, int argc, char **argv, const char *name, const char *what,
              const struct cli_opt *own);

/* Loads c->scenario (default scenarios/default.ini) with the --set overrides.
 * Prints "<name>: message" and returns 1 on an error, else 0. */
int cli_scenario(const struct cli *c, const char *name, struct scenario *s);

/* cli_parse, then cli_scenario into s: what every daemon's main does first. Returns 0,
 * or 1 after printing why. */
int cli_load(struct cli *c, int argc, char **argv, const char *name, const char *what,
             const struct cli_opt *own, struct scenario *s);

/* Runs the stage of ops on self (node/stage.h) for the bench and scenario of c and s
 * until the run ends: node_run with the common options. Returns the exit status. */
struct stage_ops;
int cli_run_stage(const struct cli *c, const struct scenario *s, const struct stage_ops *ops,
                  void *self);

/* Applies the scenario's [bench] waiting to the node and, in realtime mode, the
 * realtime set-up (SCHED_FIFO, mlockall, CPU cpu), warning on stderr about what is not
 * permitted. */
struct node;
void cli_setup_node(const struct scenario *s, struct node *n, const char *name, int cpu);

#endif
