/* outdir_write_resolved (rundir/resolved.h). */
#include <errno.h>
#include <stdio.h>

#include "rundir/resolved.h"
#include "rundir/outdir.h"
#include "plant/plant.h"
#include "scenario/scenario.h"

int outdir_write_resolved(const char *dir, const struct scenario *s, const char *what,
                          struct hb_err *e)
{
    for (int i = 0; i < scenario_naxes(s); i++) {
        char pf[64];
        scenario_axis_params_file(s, i, "params.ini", pf, sizeof pf);
        FILE *f = outdir_fopen(dir, pf, e);
        if (!f)
            return -EIO;
        if (i == 0)
            fprintf(f, "; resolved plant parameters of this %s (from %s and the [plant] "
                       "overrides)\n",
                    what, s->params_path);
        else
            fprintf(f, "; resolved plant parameters of axis %s of this %s (from %s and the "
                       "overrides)\n",
                    s->axes[i].name, what, s->axes[i].params_path);
        plant_params_write(i ? &s->axes[i].plant : &s->plant, f);
        int rc = outdir_fclose(f, dir, pf, e);
        if (rc < 0)
            return rc;
    }
    FILE *f = outdir_fopen(dir, "scenario.ini", e);
    if (!f)
        return -EIO;
    scenario_write(s, f, "params.ini");
    return outdir_fclose(f, dir, "scenario.ini", e);
}
