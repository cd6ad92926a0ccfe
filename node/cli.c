#include "node/cli.h"

#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "node/daemon.h"
#include "node/node.h"
#include "node/stage.h"

int cli_parse(struct cli *c, int argc, char **argv, const char *name, const char *what,
              const struct cli_opt *own)
{
    struct option opts[16] = {{"instance", required_argument, 0, 'i'},
                              {"scenario", required_argument, 0, 's'},
                              {"set", required_argument, 0, 'S'},
                              {"ticks", required_argument, 0, 'n'},
                              {"help", no_argument, 0, 'h'}};
    int nown = 0;
    for (; own && own[nown].name && nown < 10; nown++)
        opts[5 + nown] = (struct option){own[nown].name, required_argument, 0, 1000 + nown};
    memset(c, 0, sizeof *c);
    c->instance = "hil";
    c->scenario = "scenarios/default.ini";
    c->ticks = -1;
    int o;
    optind = 1;
    while ((o = getopt_long(argc, argv, "i:s:S:n:h", opts, NULL)) != -1) {
        switch (o) {
        case 'i':
            c->instance = optarg;
            break;
        case 's':
            c->scenario = optarg;
            break;
        case 'S':
            if (c->nsets == 32) {
                fprintf(stderr, "%s: too many --set\n", name);
                return 1;
            }
            c->sets[c->nsets++] = optarg;
            break;
        case 'n': {
            char *end;
            c->ticks = strtol(optarg, &end, 10);
            if (*end || c->ticks <= 0) {
                fprintf(stderr, "%s: --ticks %s: expected a positive number\n", name, optarg);
                return 1;
            }
            break;
        }
        case 'h':
            printf("usage: %s [options]\n%s\n\n", name, what);
            for (int i = 0; i < nown; i++)
                printf("%s\n", own[i].help);
            printf("  -i, --instance NAME    bench instance (default: hil)\n"
                   "  -s, --scenario FILE    scenario (hil run passes the resolved one of the\n"
                   "                         run directory; default scenarios/default.ini)\n"
                   "  -S, --set SEC.KEY=VAL  override a scenario key\n"
                   "  -n, --ticks N          exit after N ticks (tests)\n"
                   "  -h, --help             this text\n\n"
                   "It attaches to a running bench instance; `hil run` starts it.\n"
                   "example: %s --instance bench1 --scenario runs/x/scenario.ini\n",
                   name);
            exit(0);
        default:
            if (o >= 1000 && o < 1000 + nown) {
                *own[o - 1000].value = optarg;
                break;
            }
            fprintf(stderr, "%s: try --help\n", name);
            return 1;
        }
    }
    if (optind < argc) {
        fprintf(stderr, "%s: unexpected argument '%s' (try --help)\n", name, argv[optind]);
        return 1;
    }
    return 0;
}

int cli_scenario(const struct cli *c, const char *name, struct scenario *s)
{
    struct hb_err e = {0};
    if (scenario_load(s, c->scenario, c->sets, c->nsets, &e) < 0) {
        fprintf(stderr, "%s: %s\n", name, e.msg);
        return 1;
    }
    return 0;
}

int cli_load(struct cli *c, int argc, char **argv, const char *name, const char *what,
             const struct cli_opt *own, struct scenario *s)
{
    return cli_parse(c, argc, argv, name, what, own) || cli_scenario(c, name, s);
}

int cli_run_stage(const struct cli *c, const struct scenario *s, const struct stage_ops *ops,
                  void *self)
{
    struct stage st = {ops, self, NULL, 0, NULL};
    return node_run(&st,
                    &(struct node_run_cfg){.instance = c->instance, .s = s, .ticks = c->ticks});
}

void cli_setup_node(const struct scenario *s, struct node *n, const char *name, int cpu)
{
    node_set_wait(n, s->bench.wait, scenario_spin_ns(s, n->lockstep));
    if (s->bench.mode != SCEN_REALTIME || s->bench.rt_prio <= 0)
        return;
    char warn[300];
    if (daemon_rt_setup(s->bench.rt_prio, s->bench.rt_pin ? cpu : -1, warn, sizeof warn))
        fprintf(stderr, "%s: warning: realtime set-up incomplete: %s\n", name, warn);
}
