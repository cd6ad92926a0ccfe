/* Fuzz target: hil doctor's analysis (doctor_run and doctor_write_json, doctor/doctor.h)
 * on arbitrary records; fuzz_doctor_csv fuzzes only the loader in front of it.
 *
 * A record that passes the loader's checks is hundreds of rows long, so the input is
 * not a CSV but the recipe of one, which a mutation keeps meaningful:
 *
 *   byte 0  the rate: 500, 1000, 2000, 4000 or 10000 Hz
 *   byte 1  bits 0-1: the replay's rate (the doctor's default, 20, 40 or 80 kHz: the
 *           plant refuses much less at the paper's friction; at most MAX_PLANT_STEPS a
 *           replay); bits 2-3: how the positions come
 *           about (0 increments, 1 integrated accelerations, 2 and 3 the plant library
 *           driven by the command, with the truth of byte 3); bit 4: a linear scale;
 *           bit 5: a second step (max_steps 2, else 1); bit 6: windows of 100 samples
 *           (else 50); bit 7: the motor starts at x = 0
 *   byte 2  rows: 1000 + 4 * byte
 *   byte 3  switches of the base model (paper.ini's values): bit 0 Coulomb off, 1 Stribeck
 *           off, 2 viscous off, 3 backlash on, 4 cogging on, 5 offset force on, 6 mass
 *           90 kg, 7 feedback delay on; in the plant modes the truth is the base with
 *           these bits flipped
 *   then    (u, a, t) byte triples, repeated to the record's length: u the command
 *           (int8 / 12.7 V), a the position increment (0.1 um), acceleration (10 mm/s^2)
 *           or nothing (plant modes), t the scale's deviation from the motor (10 nm)
 *
 * Each input is bounded in time: at most 2020 rows, 2 steps, one thread, and the
 * substeps cut so that a replay of the record is at most 5e4 plant steps (so a
 * 500 Hz record replays at 12 kHz, not 80): a few hundred replays of that. An input
 * of 2020 rows at 500 Hz with 160 substeps took 14 s under ASan before the cut.
 *
 * What doctor_run promises when it accepts a record: every gap and the floor finite and
 * >= 0; every step shrinks the gap; no more steps than asked for; the final model is one
 * the plant accepts at the replay's rate; doctor.json is valid JSON (jansson reads it
 * back) with one entry per step; a record that does not move is refused. When it
 * refuses: a negative errno it documents and a message. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

#include "doctor/doctor.h"
#include "plant/plant.h"
#include "tests/fuzz/fuzz.h"

#define MAX_PLANT_STEPS 50000 /* per replay of the record */

static void base_of(struct plant_params *p, unsigned bits)
{
    plant_params_default(p);
    p->coulomb = !(bits & 1);
    p->stribeck = !(bits & 2) && p->coulomb; /* a Stribeck term needs its Coulomb level */
    p->viscous = !(bits & 4);
    p->backlash = (bits & 8) != 0;
    p->cogging = (bits & 16) != 0;
    p->offset_force = (bits & 32) != 0;
    p->mass_kg = bits & 64 ? 90 : 75;
    p->feedback_delay = (bits & 128) != 0;
}

int fuzz_doctor(const uint8_t *data, size_t size)
{
    if (size < 7)
        return 0;
    static const double rates[] = {500, 1000, 2000, 4000, 10000};
    double rate = rates[data[0] % 5], dt = 1 / rate;
    static const double plant_hz[] = {0, 20000, 40000, 80000};
    double hz = plant_hz[data[1] & 3];
    int mode = (data[1] >> 2) & 3;
    /* the default as docs/doctor.md gives it: 8 substeps within 20 .. 80 kHz */
    int sub = (int)lround((hz > 0 ? hz : fmin(fmax(8 * rate, 20000), 80000)) * dt);
    size_t n = 1000 + 4 * (size_t)data[2];
    sub = sub * n > MAX_PLANT_STEPS ? (int)(MAX_PLANT_STEPS / n) : sub;
    sub = sub < 1 ? 1 : sub;
    bool table = data[1] & 16;
    unsigned bits = data[3];
    const uint8_t *s = data + 4;
    size_t ns = (size - 4) / 3;
    double *u = malloc(n * sizeof *u), *xm = malloc(n * sizeof *xm),
           *xt = malloc(n * sizeof *xt);
    struct plant *pl = malloc(sizeof *pl);
    if (!u || !xm || !xt || !pl)
        goto out;
    struct plant_params base, truth;
    base_of(&base, bits);
    base_of(&truth, ~bits & 0xff);
    double x = data[1] & 128 ? 0 : base.x0_m, v = 0;
    struct hb_err e = {0};
    bool plant_mode = mode >= 2;
    if (plant_mode) {
        truth.x0_m = base.x0_m;
        truth.endstops = false;
        if (plant_init(pl, &truth, dt / sub, &e) < 0)
            goto out;
    }
    bool moves = false;
    for (size_t k = 0; k < n; k++) {
        const uint8_t *r = s + 3 * (k % ns);
        u[k] = (int8_t)r[0] / 12.7;
        if (plant_mode) {
            /* the positions read at t_k, then row k's command over the sample */
            struct plant_out o;
            plant_frame(pl, k ? u[k - 1] : 0, k > 0, k ? sub : 0, &o);
            xm[k] = o.x_motor_m, xt[k] = o.x_scale_m;
        } else {
            if (mode == 0)
                x += (int8_t)r[1] * 1e-7;
            else
                v += (int8_t)r[1] * 1e-2 * dt, x += v * dt;
            xm[k] = x;
            xt[k] = x + (int8_t)r[2] * 1e-8;
        }
        moves = moves || xm[k] != xm[0];
    }
    struct doctor_data d;
    if (doctor_data_set(&d, n, dt, u, xm, table ? xt : NULL, NULL, NULL, "fuzz", &e) < 0)
        goto out;
    struct doctor_opts o;
    doctor_opts_default(&o);
    o.plant_hz = rate * sub;
    o.window_s = (data[1] & 64 ? 100 : 50) * dt;
    o.max_steps = data[1] & 32 ? 2 : 1;
    o.threads = 1;
    struct doctor_result res;
    int rc = doctor_run(&d, &base, &o, &res, &e);
    if (rc < 0) {
        FUZZ_ASSERT(rc == -EINVAL || rc == -ERANGE || rc == -ENOMEM);
        FUZZ_ASSERT(e.msg[0] != 0);
    } else {
        FUZZ_ASSERT(moves);
        FUZZ_ASSERT(res.nsteps >= 0 && res.nsteps <= o.max_steps);
        FUZZ_ASSERT(res.n_windows_moving >= 1);
        FUZZ_ASSERT(isfinite(res.gap_floor_um) && res.gap_floor_um >= 0);
        FUZZ_ASSERT(isfinite(res.gap_before.total_um) && res.gap_before.total_um >= 0);
        double prev = res.gap_before.total_um;
        for (int i = 0; i < res.nsteps; i++) {
            double g = res.steps[i].gap_after.total_um;
            FUZZ_ASSERT(isfinite(g) && g >= 0 && g < prev);
            prev = g;
        }
        FUZZ_ASSERT(res.gap_after.total_um == prev);
        struct plant_params m = res.model;
        m.quantisation = m.endstops = false;
        FUZZ_ASSERT(plant_init(pl, &m, 1 / res.plant_hz, NULL) == 0);
        char *buf = NULL;
        size_t len = 0;
        FILE *f = open_memstream(&buf, &len);
        if (f) {
            int jrc = doctor_write_json(&res, "fuzz", "base", f);
            fclose(f);
            FUZZ_ASSERT(jrc == 0 || jrc == -ENOMEM);
            if (jrc == 0) {
                json_error_t je;
                json_t *j = json_loadb(buf, len, 0, &je);
                FUZZ_ASSERT(j != NULL);
                FUZZ_ASSERT(json_array_size(json_object_get(j, "steps")) == (size_t)res.nsteps);
                json_decref(j);
            }
        }
        free(buf);
        doctor_result_free(&res);
    }
    doctor_data_free(&d);
out:
    free(u), free(xm), free(xt), free(pl);
    return 0;
}

FUZZ_ENTRY(doctor)
