/* iod: the bench's I/O between the controller and the simulated axis: the iod stage
 * (iod/stage.h) run by node_run.
 *
 * Each frame: the driver reads the controller's command (the paper's ADC), iod
 * publishes it on `cmd`; then it reads the feedback of the frame from `fb` (after
 * faultd) and the driver outputs it to the controller (the paper's encoder
 * interface). The hardware is behind the driver table of iod/driver.h. */
#include "iod/stage.h"
#include "node/cli.h"

int main(int argc, char **argv)
{
    struct cli c;
    static struct scenario s;
    if (cli_load(&c, argc, argv, "iod",
                 "The bench's I/O: the controller's command in (cmd ring), the encoder\n"
                 "counts out (fb ring), through the driver of [iod] driver (shmwire,\n"
                 "socketcan, lcm).",
                 NULL, &s))
        return 1;
    static struct iod_stage self;
    self.drv = iod_driver_for(s.iod.driver);
    return cli_run_stage(&c, &s, &iod_stage_ops, &self);
}
