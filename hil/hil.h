/* hil: the one command users type. Each subcommand is a function taking its own
 * argv (argv[0] is the subcommand's name) and returning the exit code. */
#ifndef HIL_HIL_HIL_H
#define HIL_HIL_HIL_H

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

#endif
