#include "logd/figures.h"

#include <math.h>
#include <string.h>

void figures_init(struct figures *f, const struct scenario *s)
{
    memset(f, 0, sizeof *f);
    metrics_init(&f->m, s);
}

void figures_feed(struct figures *f, enum hil_msg_kind kind, const void *msg)
{
    if (kind == HIL_MSG_STATE) {
        /* A state whose ctrl never came (a tap lost it) still counts as a frame. */
        if (f->have_st)
            metrics_frame(&f->m, &f->st, NULL);
        memcpy(&f->st, msg, sizeof f->st);
        f->have_st = true;
    } else if (kind == HIL_MSG_CTRL) {
        const hil_ctrl_t *c = msg;
        if (f->have_st && f->st.tick == c->tick) {
            metrics_frame(&f->m, &f->st, c);
            f->have_st = false;
        }
    }
}

void figures_fill(const struct figures *f, hil_figures_t *out)
{
    const struct metrics *m = &f->m;
    out->tick = m->ticks - 1;
    out->fe_peak_um = metrics_fe_peak_um(m);
    out->fe_rms_um = metrics_fe_rms_um(m);
    out->table_err_peak_um = m->fe_n ? m->table_err_peak * 1e6 : NAN;
    out->killed = m->killed;
    out->kill_time_s = m->killed ? m->kill_tick * m->frame_s : NAN;
}
