/* rigidd: an example of a replacement plant daemon (examples/README.md). A scenario
 * selects it with [bench] plant_daemon = rigidd; hil run then starts it in plantd's
 * place. Like every daemon, its main.c is wiring: the stage is in stage.c. */
#include "examples/rigidd/stage.h"
#include "node/cli.h"

int main(int argc, char **argv)
{
    struct cli c;
    static struct scenario s;
    if (cli_load(&c, argc, argv, "rigidd",
                 "A replacement plant: the axis as one rigid mass with viscous friction\n"
                 "(the scenario's [plant] mass_kg, kt_nm_per_v, lead_m, muv_pos_nspm), in\n"
                 "plantd's place: reads `drive`, writes `state`.",
                 NULL, &s))
        return 1;
    static struct rigid_stage self;
    return cli_run_stage(&c, &s, &rigid_stage_ops, &self);
}
