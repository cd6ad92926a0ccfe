/* halsampler: a recording made with LinuxCNC's halsampler(1), read as measured data.
 *
 * halsampler is what the owner of a LinuxCNC machine records with: the sampler(9)
 * component samples HAL pins once per period of its thread, and halsampler prints
 * one line per sample, the pins in the order of the sampler's cfg string, separated
 * by spaces, floats with six decimals. There is no header, no time and no unit; with
 * -t the sample number comes first; a line "overrun" marks samples the FIFO lost.
 * So a map file (INI) says what the columns are:
 *
 *     [halsampler]
 *     period_s = 0.0002   ; the period of the thread sampler runs in
 *     tagged = on         ; recorded with halsampler -t
 *     overrun = error     ; or skip: keep the longest stretch without a gap
 *     [u_V]               ; the drive's command
 *     column = 2          ; counting from 1 (the tag is column 1)
 *     scale = 1           ; the column times scale is the value in unit
 *     unit = V            ; V or mV
 *     [x_motor_m]         ; the motor encoder (table-equivalent), required
 *     column = 3
 *     unit = mm           ; m, mm, um or in
 *     [x_table_m]         ; the linear scale (optional: one sensor)
 *     column = 4
 *     unit = mm
 *     [x_ref_m]           ; the commanded position (optional)
 *
 * halsampler_load gives a struct csv (common/csv.h) with the columns t_s (the sample
 * number times period_s), u_V, x_motor_m and those of x_table_m, x_ref_m that are
 * mapped, in SI units, each row's line its line in the recording: what hil doctor and
 * hil replay read from a CSV. Row k holds what the sampler saw in period k: the
 * command written in it and the positions read at its start, the convention of
 * docs/doctor.md section 1 when sampler runs after the loops in the servo thread.
 *
 * A gap (an overrun line, or with tags a sample number that does not follow) is, with
 * overrun = error, an error naming its line; with skip, the longest stretch without
 * one is kept and note says what was dropped.
 *
 *     struct csv t; char note[300];
 *     if (halsampler_load(&t, "axis.txt", "axis.map", note, sizeof note, &e) < 0) die(e.msg);
 */
#ifndef HIL_COMMON_HALSAMPLER_H
#define HIL_COMMON_HALSAMPLER_H

#include <stddef.h>

#include "common/csv.h"
#include "common/err.h"

/* Returns 0, or negative errno with a message naming the file, its line and column
 * (a map key that is missing or wrong, a line with too few or malformed values, a
 * gap with overrun = error, fewer than two samples), -ENOMEM. note ("" when nothing
 * was dropped) may be NULL. */
int halsampler_load(struct csv *t, const char *path, const char *map, char *note,
                    size_t notelen, struct hb_err *e);

#endif
