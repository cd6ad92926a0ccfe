/* hil: the bench's front command. */
#include <stdio.h>
#include <string.h>

#include "hil/hil.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: hil COMMAND [ARGS]\n\n"
            "  run SCENARIO.ini [--out DIR] [--mode lockstep|realtime] [--set sec.key=val]...\n"
            "        start a bench, run the scenario, write the run directory\n"
            "  replay RUN.lcm|CMD.csv [--params P.ini] --out DIR\n"
            "        drive the plant offline with logged (or CSV) commands\n"
            "  log export RUN.lcm [--channels cmd,drive,state,fb,ctrl,event]\n"
            "        a run log as CSV on stdout, one row per tick\n"
            "  doctor --data MEASURED.csv|RUN.lcm --params BASE.ini --out DIR\n"
            "        find the physical effect the model is missing, add it, show the gap\n"
            "  sweep SCENARIO.ini --vary sec.key=v1,v2,... [--out DIR]\n"
            "        run a scenario once per value and overlay the results\n"
            "  campaign CAMPAIGN.ini [--out DIR] [--jobs N] [--engine bench|inproc] [--slurm]\n"
            "        run a campaign's cases (grids, fault matrices, Monte Carlo) here or on\n"
            "        Slurm, resumably; campaign.csv, campaign.json and plots\n"
            "  scope [--listen 127.0.0.1:8080] [--instance NAME] [--runs DIR]\n"
            "        watch a running bench in the browser, inject faults, compare runs\n"
            "  fault KIND on|off [VALUE] [--channel C] [--instance NAME]\n"
            "        switch a manual fault of a running bench (as hil scope's buttons)\n"
            "  status [--instance NAME]\n"
            "        a running bench's clock, participants and losses as JSON\n\n"
            "hil COMMAND --help shows a command's options.\n");
}

int main(int argc, char **argv)
{
    if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
        usage(argc < 2 ? stderr : stdout);
        return argc < 2 ? 1 : 0;
    }
    static const struct {
        const char *name;
        int (*fn)(int, char **);
    } cmds[] = {{"run", hil_cmd_run},       {"replay", hil_cmd_replay},
                {"log", hil_cmd_log},       {"doctor", hil_cmd_doctor},
                {"sweep", hil_cmd_sweep},   {"campaign", hil_cmd_campaign},
                {"fault", hil_cmd_fault},   {"scope", hil_cmd_scope},
                {"status", hil_cmd_status}};
    for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
        if (!strcmp(argv[1], cmds[i].name))
            return cmds[i].fn(argc - 1, argv + 1);
    fprintf(stderr, "hil: unknown command '%s'\n", argv[1]);
    usage(stderr);
    return 1;
}
