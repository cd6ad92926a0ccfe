#include "loop/loop.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ctrld/ctrl.h"
#include "faultd/faults.h"
#include "iod/ifmodel.h"
#include "plant/plant.h"
#include "plant/state_msg.h"

static void event(const struct loop_hooks *h, int64_t k, const char *src, int code, bool on,
                  double value, const char *text)
{
    if (!h->event)
        return;
    hil_event_t ev = {0};
    ev.tick = k;
    ev.code = code;
    ev.on = on;
    ev.value = value;
    hil_msg_strcpy(ev.source, sizeof ev.source, src);
    hil_msg_strcpy(ev.text, sizeof ev.text, text);
    h->event(h->arg, &ev);
}

int64_t loop_run(const struct scenario *s, const struct loop_hooks *h, struct hil_err *e)
{
    struct ctrl *c = calloc(1, sizeof *c);
    struct plant *pl = calloc(1, sizeof *pl);
    struct faults *f = calloc(1, sizeof *f);
    int64_t(*line)[2] = calloc(1, FAULTS_LINE_BYTES);
    struct ifmodel io;
    int64_t rc = -ENOMEM, k = 0;
    if (!c || !pl || !f || !line) {
        hil_err_set(e, -ENOMEM, "out of memory");
        goto out;
    }
    if ((rc = ctrl_init(c, s, e)) < 0 || (rc = plant_init(pl, &s->plant, 1.0 / s->bench.plant_hz, e)) < 0 ||
        (rc = faults_init(f, s, line, e)) < 0 || (rc = ifmodel_init(&io, s)) < 0)
        goto out;
    int substeps = (int)(s->bench.plant_hz / s->bench.frame_hz);
    int64_t n = scenario_ticks(s);
    hil_fb_t wire_enc = {0};
    int32_t last_flags = PLANT_FLAG_STUCK;
    for (k = 0; k < n; k++) {
        /* ctrld: the encoder lines as they were at the end of the previous frame. */
        struct ctrl_fb cfb = {wire_enc.motor_counts, wire_enc.scale_counts, wire_enc.flags};
        struct ctrl_out co;
        ctrl_step(c, k, k > 0 ? &cfb : NULL, &co);
        if (co.killed_now) {
            char t[128];
            ctrl_kill_text(c, &co, t, sizeof t);
            event(h, k, "ctrld", HIL_EV_KILL, true, co.msg.fe_m, t);
        }
        /* iod: the ADC samples the DAC. */
        hil_cmd_t cmd = {.tick = k, .enable = co.enable};
        cmd.u_v = ifmodel_adc(&io, co.u_v, k, &cmd.flags);
        /* faultd: switches, then the command path. */
        struct faults_event fev[SCEN_MAX_FAULTS];
        int nf = faults_update(f, k, fev, SCEN_MAX_FAULTS);
        for (int i = 0; i < nf; i++)
            event(h, k, "faultd", HIL_EV_FAULT, fev[i].on, fev[i].value, fev[i].text);
        hil_drive_t drive;
        faults_cmd(f, k, &cmd, &drive);
        /* plantd */
        struct plant_out o;
        plant_frame(pl, drive.u_v, drive.enable, substeps, &o);
        hil_state_t st = plant_state_msg(k, &o);
        char t[64];
        int ev = plant_end_stop_event(last_flags, o.flags, t, sizeof t);
        if (ev >= 0)
            event(h, k, "plantd", HIL_EV_END_STOP, ev, o.x_table_m, t);
        last_flags = o.flags;
        /* faultd: the feedback path; iod: the encoder outputs. */
        hil_fb_t fb;
        faults_fb(f, k, &st, &fb);
        ifmodel_encoders(&io, &fb, &wire_enc);
        if (h->frame) {
            struct loop_frame fr = {&cmd, &drive, &st, &fb, &co.msg};
            if (h->frame(h->arg, &fr)) {
                k++;
                break;
            }
        }
    }
    rc = k;
out:
    free(c);
    free(pl);
    free(f);
    free(line);
    return rc;
}
