/* doctor_gen: writes measured-like data with hidden effects for hil doctor (see
 * docgen.h for the CSV's timing and measurement model).
 *
 *     build/bin/doctor_gen --out case.csv --seed 3 --set plant.backlash=on \
 *         --set plant.backlash_m=4e-6
 */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>

#include "tests/doctor/docgen.h"

static void usage(FILE *f)
{
    fprintf(
        f,
        "usage: doctor_gen --out FILE.csv [--scenario S.ini] [--seed N]\n"
        "                  [--motor-noise M] [--scale-noise M] [--set section.key=value]...\n"
        "  writes t_s,u_V,x_motor_m,x_table_m,x_ref_m from an in-process bench run;\n"
        "  --set gives the truth, e.g. --set plant.backlash=on --set plant.backlash_m=4e-6\n");
}

int main(int argc, char **argv)
{
    static const struct option opts[] = {{"out", required_argument, 0, 'o'},
                                         {"scenario", required_argument, 0, 'c'},
                                         {"seed", required_argument, 0, 's'},
                                         {"motor-noise", required_argument, 0, 'm'},
                                         {"scale-noise", required_argument, 0, 'n'},
                                         {"set", required_argument, 0, 'S'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    struct docgen_opts o = docgen_defaults();
    const char *out = NULL;
    char *sets[64];
    int nsets = 0, c;
    while ((c = getopt_long(argc, argv, "o:c:s:m:n:S:h", opts, NULL)) != -1) {
        switch (c) {
        case 'o':
            out = optarg;
            break;
        case 'c':
            o.scenario = optarg;
            break;
        case 's':
            o.seed = strtoull(optarg, NULL, 10);
            break;
        case 'm':
            o.motor_noise_m = atof(optarg);
            break;
        case 'n':
            o.scale_noise_m = atof(optarg);
            break;
        case 'S':
            if (nsets == 64) {
                fprintf(stderr, "doctor_gen: at most 64 --set\n");
                return 1;
            }
            sets[nsets++] = optarg;
            break;
        case 'h':
            usage(stdout);
            return 0;
        default:
            usage(stderr);
            return 1;
        }
    }
    if (!out || optind != argc) {
        usage(stderr);
        return 1;
    }
    o.sets = sets;
    o.nsets = nsets;
    struct hil_err e = {0};
    int64_t n = docgen_run(&o, out, NULL, &e);
    if (n < 0) {
        fprintf(stderr, "doctor_gen: %s\n", e.msg);
        return 1;
    }
    printf("%lld rows written to %s\n", (long long)n, out);
    return 0;
}
