/* ctrld: the reference motion controller as a daemon (ctrld/ctrl.h), standing in for
 * the paper's commercial controller: the controller stage (ctrld/stage.h) run by
 * node_run. It is the head of the loop: each servo cycle it waits for the clock,
 * reads its encoder interface, runs the servo loops and writes its DAC, through the
 * driver of [controller] driver. What it saw and did goes on `ctrl`. */
#include "ctrld/stage.h"
#include "node/cli.h"

int main(int argc, char **argv)
{
    struct cli c;
    static struct scenario s;
    if (cli_load(&c, argc, argv, "ctrld",
                 "The reference controller: trajectory, position loop P, velocity loop PI,\n"
                 "feedforward, following-error limit; semi- or full-closed loop ([controller]\n"
                 "loop). It talks to the bench through its driver ([controller] driver).",
                 NULL, &s))
        return 1;
    static struct ctrl_stage self;
    self.drv = ctrl_driver_for(s.ctrl.driver);
    return cli_run_stage(&c, &s, &ctrl_stage_ops, &self);
}
