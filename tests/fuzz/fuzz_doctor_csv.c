/* Fuzz target: hil doctor's measured-data loader through the public doctor API
 * (doctor_data_load_csv, doctor/doctor.h; owned by the doctor work, fuzzed here).
 * Input: the bytes of a CSV file. */
#include <math.h>

#include "doctor/doctor.h"
#include "tests/fuzz/fuzz.h"

int fuzz_doctor_csv(const uint8_t *data, size_t size)
{
    char path[64];
    int fd = fuzz_memfile(data, size, path, sizeof path);
    if (fd < 0)
        return 0;
    struct doctor_data d;
    struct hb_err e;
    if (doctor_data_load_csv(&d, path, &e) == 0) {
        /* doctor/doctor.h: uniformly sampled, finite. */
        FUZZ_ASSERT(d.n > 0 && d.dt_s > 0 && isfinite(d.dt_s));
        for (size_t k = 0; k < d.n; k++)
            FUZZ_ASSERT(isfinite(d.u_v[k]) && isfinite(d.x_motor_m[k]) &&
                        isfinite(d.x_table_m[k]));
        doctor_data_free(&d);
    }
    close(fd);
    return 0;
}

FUZZ_ENTRY(doctor_csv)
