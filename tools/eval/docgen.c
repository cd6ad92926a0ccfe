/* docgen: the bench run in one process, its frames written as measured data.
 * docgen.h states the CSV's timing and measurement model. */
#include "tools/eval/docgen.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/rng.h"
#include "loop/loop.h"
#include "scenario/scenario.h"

/* Streams of the measurement noise (distinct from the bench's own). */
#define STREAM_MOTOR (RNG_STREAM_USER + 11)
#define STREAM_SCALE (RNG_STREAM_USER + 12)

struct docgen_opts docgen_defaults(void)
{
    return (struct docgen_opts){.scenario = "tools/eval/excite.ini",
                                .seed = 1,
                                .motor_noise_m = 2e-9,
                                .scale_noise_m = 20e-9};
}

struct sink {
    FILE *f;
    const struct docgen_opts *o;
    double frame_s, motor_res_m, scale_res_m;
    int64_t row;
    int64_t motor_counts, scale_counts; /* readings at the start of the next row */
};

static void write_row(struct sink *k, double u_v, double x_ref)
{
    double xm = (double)k->motor_counts * k->motor_res_m +
                k->o->motor_noise_m * rng_gauss(k->o->seed, k->row, STREAM_MOTOR);
    double xt = (double)k->scale_counts * k->scale_res_m +
                k->o->scale_noise_m * rng_gauss(k->o->seed, k->row, STREAM_SCALE);
    fprintf(k->f, "%.10g,%.10g,%.13g,%.13g,%.13g\n", (double)k->row * k->frame_s, u_v, xm, xt,
            x_ref);
    k->row++;
}

static int on_frame(void *arg, const struct loop_frame *fr)
{
    struct sink *k = arg;
    /* This frame's command with the readings at its start; then the readings at its
     * end become the next row's. */
    write_row(k, fr->drive->enable ? fr->drive->u_v : 0.0, fr->ctrl->x_ref_m);
    k->motor_counts = fr->state->motor_counts;
    k->scale_counts = fr->state->scale_counts;
    return 0;
}

int64_t docgen_run(const struct docgen_opts *o, const char *csv_path,
                   struct plant_params *truth, struct hb_err *e)
{
    char seedset[64];
    snprintf(seedset, sizeof seedset, "bench.seed=%llu", (unsigned long long)o->seed);
    int nsets = o->nsets + 1;
    char **sets = calloc((size_t)nsets, sizeof *sets);
    if (!sets)
        return hb_err_set(e, -ENOMEM, "out of memory");
    sets[0] = seedset;
    for (int i = 0; i < o->nsets; i++)
        sets[i + 1] = o->sets[i];
    struct scenario *s = calloc(1, sizeof *s);
    struct plant *pl = calloc(1, sizeof *pl);
    FILE *f = NULL;
    int64_t rc = -ENOMEM;
    if (!s || !pl) {
        hb_err_set(e, -ENOMEM, "out of memory");
        goto out_free;
    }
    if ((rc = scenario_load(s, o->scenario, sets, nsets, e)) < 0)
        goto out_free;
    if (truth)
        *truth = s->plant;
    /* The readings before the first frame: the plant at rest where plant_init puts it. */
    if ((rc = plant_init(pl, &s->plant, 1.0 / s->bench.plant_hz, e)) < 0)
        goto out_scen;
    struct plant_out po;
    plant_frame(pl, 0, false, 0, &po);
    f = fopen(csv_path, "w");
    if (!f) {
        rc = hb_err_set(e, -errno, "%s: %s", csv_path, strerror(errno));
        goto out_scen;
    }
    fprintf(f, "# hil doctor test data: %s, seed %llu, motor noise %g m, scale noise %g m\n",
            o->scenario, (unsigned long long)o->seed, o->motor_noise_m, o->scale_noise_m);
    fprintf(f, "# truth:");
    for (int i = 0; i < o->nsets; i++)
        fprintf(f, " %s", o->sets[i]);
    fprintf(f, "\nt_s,u_V,x_motor_m,x_table_m,x_ref_m\n");
    struct sink k = {f,
                     o,
                     1.0 / s->bench.frame_hz,
                     s->plant.lead_m / (double)s->plant.motor_counts_per_rev,
                     s->plant.scale_res_m,
                     0,
                     po.motor_counts,
                     po.scale_counts};
    struct loop_hooks h = {.frame = on_frame, .arg = &k};
    rc = loop_run(s, &h, e);
    if (rc >= 0)
        rc = k.row;
    if (fclose(f) != 0 && rc >= 0)
        rc = hb_err_set(e, -EIO, "%s: write failed", csv_path);
out_scen:
    scenario_free(s);
out_free:
    free(s);
    free(pl);
    free(sets);
    return rc;
}
