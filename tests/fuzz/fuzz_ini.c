/* Fuzz target: the INI loaders: scenario_load (scenario/scenario.h, with the plant
 * parameters it reads and checks, and no process started) and plant_params_load
 * (plant/plant.h). What is accepted must survive a round trip: the scenario and params
 * files the bench writes from it (scenario_write, plant_params_write, as hil run writes
 * the run directory) must load again with the same numbers, or the daemons would read
 * another scenario than hil checked. Input: byte 0 picks the loader (even: scenario,
 * odd: params file), the rest is the file. */
#include <math.h>
#include <string.h>

#include "plant/plant.h"
#include "scenario/scenario.h"
#include "tests/fuzz/fuzz.h"

/* The text plant_params_write gives for p (every key, %.17g), malloc'd. */
static char *params_text(const struct plant_params *p)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    FUZZ_ASSERT(f && plant_params_write(p, f) == 0);
    fclose(f);
    return buf;
}

/* The numbers of two parameter sets are identical (origins aside). */
static void same_plant(const struct plant_params *a, const struct plant_params *b)
{
    char *x = params_text(a), *y = params_text(b);
    FUZZ_ASSERT(!strcmp(x, y));
    free(x);
    free(y);
}

static int write_params(const struct plant_params *p, char *path, size_t len)
{
    int fd = fuzz_memfile(NULL, 0, path, len);
    FILE *f = fd >= 0 ? fdopen(dup(fd), "w") : NULL;
    FUZZ_ASSERT(f);
    FUZZ_ASSERT(plant_params_write(p, f) == 0);
    fclose(f);
    return fd;
}

static void scenario_round_trip(struct scenario *s)
{
    char pp[SCEN_MAX_AXES][64], sp[64];
    const char *pf[SCEN_MAX_AXES];
    int pfd[SCEN_MAX_AXES];
    for (int i = 0; i < s->naxes; i++) {
        pfd[i] = write_params(i ? &s->axes[i].plant : &s->plant, pp[i], sizeof pp[i]);
        pf[i] = pp[i];
    }
    int sfd = fuzz_memfile(NULL, 0, sp, sizeof sp);
    FILE *f = sfd >= 0 ? fdopen(dup(sfd), "w") : NULL;
    FUZZ_ASSERT(f);
    FUZZ_ASSERT(scenario_write_axes(s, f, pf) == 0);
    fclose(f);
    struct scenario t;
    struct hb_err e;
    int rc = scenario_load(&t, sp, NULL, 0, &e);
    if (rc < 0)
        fprintf(stderr, "fuzz: the written scenario does not load: %s\n", e.msg);
    FUZZ_ASSERT(rc == 0);
    FUZZ_ASSERT(t.bench.mode == s->bench.mode && t.bench.frame_hz == s->bench.frame_hz &&
                t.bench.plant_hz == s->bench.plant_hz &&
                t.bench.duration_s == s->bench.duration_s && t.bench.seed == s->bench.seed &&
                t.bench.spin_ns == s->bench.spin_ns);
    FUZZ_ASSERT(scenario_ticks(&t) == scenario_ticks(s) && scenario_ticks(s) >= 1);
    FUZZ_ASSERT(t.ctrl.kp == s->ctrl.kp && t.ctrl.loop == s->ctrl.loop &&
                t.ctrl.servo_frames == s->ctrl.servo_frames &&
                t.ctrl.fe_limit_m == s->ctrl.fe_limit_m);
    FUZZ_ASSERT(t.iod.driver == s->iod.driver && t.iod.adc_bits == s->iod.adc_bits &&
                !strcmp(t.iod.lcm_url, s->iod.lcm_url) && !strcmp(t.iod.can_if, s->iod.can_if));
    FUZZ_ASSERT(t.motion.profile == s->motion.profile);
    FUZZ_ASSERT(t.nfaults == s->nfaults);
    for (int i = 0; i < s->nfaults; i++)
        FUZZ_ASSERT(!strcmp(t.faults[i].name, s->faults[i].name) &&
                    t.faults[i].kind == s->faults[i].kind &&
                    t.faults[i].start_s == s->faults[i].start_s &&
                    t.faults[i].end_s == s->faults[i].end_s);
    same_plant(&t.plant, &s->plant);
    FUZZ_ASSERT(t.naxes == s->naxes);
    for (int i = 0; i < s->naxes; i++) {
        FUZZ_ASSERT(!strcmp(t.axes[i].name, s->axes[i].name));
        same_plant(&t.axes[i].plant, &s->axes[i].plant);
        FUZZ_ASSERT(t.axes[i].ctrl.kp == s->axes[i].ctrl.kp &&
                    t.axes[i].enc_res_m == s->axes[i].enc_res_m &&
                    t.axes[i].scale_error_ppm == s->axes[i].scale_error_ppm);
    }
    for (int i = 0; i < s->nfaults; i++)
        FUZZ_ASSERT(t.faults[i].axis == s->faults[i].axis);
    FUZZ_ASSERT(t.machine.squareness_urad == s->machine.squareness_urad);
    scenario_free(&t);
    for (int i = 0; i < s->naxes; i++)
        close(pfd[i]);
    close(sfd);
}

int fuzz_ini(const uint8_t *data, size_t size)
{
    if (size < 1)
        return 0;
    char path[64];
    int fd = fuzz_memfile(data + 1, size - 1, path, sizeof path);
    if (fd < 0)
        return 0;
    struct hb_err e;
    if (data[0] % 2 == 0) {
        static struct scenario s;
        if (scenario_load(&s, path, NULL, 0, &e) == 0) {
            FUZZ_ASSERT(s.bench.frame_hz >= 100 && s.bench.plant_hz % s.bench.frame_hz == 0);
            FUZZ_ASSERT(plant_params_plausible(&s.plant, &e) == 0);
            scenario_round_trip(&s);
            scenario_free(&s);
        }
    } else {
        struct plant_params p, q;
        if (plant_params_load(&p, path, &e) == 0) {
            FUZZ_ASSERT(plant_params_check(&p, &e) == 0);
            char pp[64];
            int pfd = write_params(&p, pp, sizeof pp);
            FUZZ_ASSERT(plant_params_load(&q, pp, &e) == 0);
            same_plant(&p, &q);
            close(pfd);
        }
    }
    close(fd);
    return 0;
}

FUZZ_ENTRY(ini)
