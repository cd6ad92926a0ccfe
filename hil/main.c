/* hil: the bench's front command. One table names every command: its synopsis, its
 * one-line help and its handler; the usage text and the dispatch both come from it. */
#include <stdio.h>
#include <string.h>

#include "hil/commands.h"

static const struct hil_command {
    const char *name;
    const char *synopsis; /* after "hil NAME " */
    const char *help;     /* what it does, one line or two ('\n' between) */
    int (*fn)(int argc, char **argv);
} commands[] = {
    {"run", "SCENARIO.ini [--out DIR] [--mode lockstep|realtime] [--set sec.key=val]...",
     "start a bench, run the scenario, write the run directory", hil_cmd_run},
    {"replay", "RUN.lcm|CMD.csv [--params P.ini] --out DIR",
     "drive the plant offline with logged (or CSV) commands", hil_cmd_replay},
    {"log", "export RUN.lcm [--channels cmd,drive,state,fb,ctrl,event]",
     "a run log as CSV on stdout, one row per tick", hil_cmd_log},
    {"doctor", "--data MEASURED.csv|RUN.lcm --params BASE.ini --out DIR",
     "find the physical effect the model is missing, add it, show the gap", hil_cmd_doctor},
    {"sweep", "SCENARIO.ini --vary sec.key=v1,v2,... [--out DIR]",
     "run a scenario once per value and overlay the results", hil_cmd_sweep},
    {"campaign", "CAMPAIGN.ini [--out DIR] [--jobs N] [--engine bench|inproc] [--slurm]",
     "run a campaign's cases (grids, fault matrices, Monte Carlo) here or on\n"
     "Slurm, resumably; campaign.csv, campaign.json and plots",
     hil_cmd_campaign},
    {"scope", "[--listen 127.0.0.1:8080] [--instance NAME] [--runs DIR]",
     "watch a running bench in the browser, inject faults, compare runs", hil_cmd_scope},
    {"fault", "KIND on|off [VALUE] [--channel C] [--instance NAME]",
     "switch a manual fault of a running bench (as hil scope's buttons)", hil_cmd_fault},
    {"status", "[--instance NAME]", "a running bench's clock, participants and losses as JSON",
     hil_cmd_status},
};
enum { NCOMMANDS = sizeof commands / sizeof commands[0] };

static void usage(FILE *f)
{
    fprintf(f, "usage: hil COMMAND [ARGS]\n\n");
    for (int i = 0; i < NCOMMANDS; i++) {
        fprintf(f, "  %s %s\n        ", commands[i].name, commands[i].synopsis);
        for (const char *c = commands[i].help; *c; c++)
            fputs(*c == '\n' ? "\n        " : (char[]){*c, 0}, f);
        fputc('\n', f);
    }
    fprintf(f, "\nhil COMMAND --help shows a command's options.\n");
}

int main(int argc, char **argv)
{
    if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
        usage(argc < 2 ? stderr : stdout);
        return argc < 2 ? 1 : 0;
    }
    for (int i = 0; i < NCOMMANDS; i++)
        if (!strcmp(argv[1], commands[i].name))
            return commands[i].fn(argc - 1, argv + 1);
    fprintf(stderr, "hil: unknown command '%s'\n", argv[1]);
    usage(stderr);
    return 1;
}
