/* hil: the one command users type. Each subcommand is a function taking its own
 * argv (argv[0] is the subcommand's name) and returning the exit code. */
#ifndef HIL_HIL_HIL_H
#define HIL_HIL_HIL_H

#include "common/conf.h"
#include "common/err.h"

int hil_cmd_run(int argc, char **argv);
int hil_cmd_replay(int argc, char **argv);
int hil_cmd_log(int argc, char **argv);
int hil_cmd_doctor(int argc, char **argv);
int hil_cmd_sweep(int argc, char **argv);
int hil_cmd_campaign(int argc, char **argv); /* hil/campaign_cmd.c */
int hil_cmd_fault(int argc, char **argv);
int hil_cmd_scope(int argc, char **argv);

/* Creates dir and its parents (like mkdir -p). Returns 0 or negative errno. */
int hil_mkdirs(const char *dir);

/* One --set of a command that takes plant parameters only (replay, doctor), in the
 * syntax every hil command uses: "plant.KEY=VALUE". A bare "KEY=VALUE" or another
 * section is -EINVAL saying so; an unknown key is found when the set is applied
 * (plant_params_apply), one left unused by conf_unused. Returns 0 or -EINVAL. */
int hil_plant_set(struct conf *sets, const char *arg, struct hil_err *e);

#endif
