/* doctor_gen: writes measured-like data with hidden effects for hil doctor (see
 * docgen.h for the CSV's timing and measurement model).
 *
 *     build/bin/doctor_gen --out case.csv --seed 3 --set plant.backlash=on \
 *         --set plant.backlash_m=4e-6
 */
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "common/cliopt.h"
#include "tools/eval/docgen.h"

static void usage(FILE *f)
{
    fprintf(
        f,
        "usage: doctor_gen --out FILE.csv [--scenario S.ini] [--seed N]\n"
        "                  [--motor-noise M] [--scale-noise M] [--set section.key=value]...\n"
        "  writes t_s,u_V,x_motor_m,x_table_m,x_ref_m from an in-process bench run;\n"
        "  --set gives the truth, e.g. --set plant.backlash=on --set plant.backlash_m=4e-6\n");
}

static int take_u64(void *arg, const char *v, char *err, size_t errlen)
{
    char *end;
    errno = 0;
    unsigned long long x = strtoull(v, &end, 10);
    if (!v[0] || *end || errno || v[0] == '-') {
        snprintf(err, errlen, "expected a whole number >= 0");
        return -EINVAL;
    }
    *(uint64_t *)arg = x;
    return 0;
}

static int take_metres(void *arg, const char *v, char *err, size_t errlen)
{
    char *end;
    double x = strtod(v, &end);
    if (!v[0] || *end || !(x >= 0 && x < 1)) {
        snprintf(err, errlen, "expected a noise in metres, 0 .. 1");
        return -EINVAL;
    }
    *(double *)arg = x;
    return 0;
}

int main(int argc, char **argv)
{
    struct docgen_opts o = docgen_defaults();
    const char *out = NULL;
    char *setv[64];
    struct cliopt_list sets = {setv, 0, 64};
    const struct cliopt opts[] = {
        {"out", 'o', CLIOPT_STR, &out, NULL, NULL},
        {"scenario", 'c', CLIOPT_STR, &o.scenario, NULL, NULL},
        {"seed", 's', CLIOPT_CALL, NULL, take_u64, &o.seed},
        {"motor-noise", 'm', CLIOPT_CALL, NULL, take_metres, &o.motor_noise_m},
        {"scale-noise", 'n', CLIOPT_CALL, NULL, take_metres, &o.scale_noise_m},
        {"set", 'S', CLIOPT_CALL, NULL, cliopt_append, &sets},
        {0}};
    int first = cliopt_parse("doctor_gen", argc, argv, opts, usage);
    if (first < 0)
        return first == CLIOPT_HELP ? 0 : 1;
    if (!out || first != argc) {
        usage(stderr);
        return 1;
    }
    o.sets = sets.v;
    o.nsets = sets.n;
    struct hb_err e = {0};
    int64_t n = docgen_run(&o, out, NULL, &e);
    if (n < 0) {
        fprintf(stderr, "doctor_gen: %s\n", e.msg);
        return 1;
    }
    printf("%lld rows written to %s\n", (long long)n, out);
    return 0;
}
