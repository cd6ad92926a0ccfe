/* hil: the one command users type. Each subcommand is a function taking its own
 * argv (argv[0] is the subcommand's name) and returning the exit code. */
#ifndef HIL_HIL_COMMANDS_H
#define HIL_HIL_COMMANDS_H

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
int hil_cmd_status(int argc, char **argv); /* hil/status.c */

/* In a child hil starts (a daemon, the run's scope), before exec: stdout and stderr
 * appended to log (opened with O_WRONLY | O_CREAT | O_APPEND | oflags; left as they
 * are when it cannot be opened), and the child in a process group of its own that
 * ignores SIGINT, so that hil stops it and the terminal's Ctrl-C does not. */
void hil_child_detach(const char *log, int oflags);

/* One --set of a command that takes plant parameters only (replay, doctor), in the
 * syntax every hil command uses: "plant.KEY=VALUE". A bare "KEY=VALUE" or another
 * section is -EINVAL saying so; an unknown key is found when the set is applied
 * (plant_params_apply), one left unused by conf_unused. Returns 0 or -EINVAL. */
int hil_plant_set(struct conf *sets, const char *arg, struct hb_err *e);

#endif
