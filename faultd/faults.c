#include "faultd/faults.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/rng.h"

enum { MOTOR = 0, SCALE = 1 };

int faults_init(struct faults *f, const struct scenario *s, int64_t (*line)[2],
                struct hb_err *e)
{
    return faults_init_axis(f, s, 0, line, e);
}

int faults_init_axis(struct faults *f, const struct scenario *s, int axis, int64_t (*line)[2],
                     struct hb_err *e)
{
    memset(f, 0, sizeof *f);
    const struct plant_params *pp = axis ? &s->axes[axis].plant : &s->plant;
    f->line = line;
    /* Each axis draws its noise and dropouts from a stream of its own; the first
     * axis's is the one-axis bench's. */
    f->seed = s->bench.seed + (uint64_t)axis * 0x9E3779B97F4A7C15ull;
    f->frame_hz = s->bench.frame_hz;
    f->res_m[MOTOR] = pp->lead_m / (double)pp->motor_counts_per_rev;
    f->res_m[SCALE] = pp->scale_res_m;
    for (int j = 0; j < s->nfaults; j++) {
        if (s->faults[j].axis != axis)
            continue;
        int i = f->n++;
        f->f[i] = s->faults[j];
        f->start[i] = scenario_tick_of(s, s->faults[j].start_s);
        f->end[i] = scenario_tick_of(s, s->faults[j].end_s);
        const struct scen_fault *ft = &s->faults[j];
        f->act[i] = (struct faults_act){
            .kind = ft->kind,
            .channel = ft->channel,
            .value = ft->kind == SCEN_FAULT_NOISE        ? ft->sigma_m
                     : ft->kind == SCEN_FAULT_DROPOUT    ? ft->p
                     : ft->kind == SCEN_FAULT_SATURATION ? ft->limit_v
                     : ft->kind == SCEN_FAULT_DELAY      ? ft->delay_ms * 1e-3
                                                         : 0,
            .start = f->start[i],
            .delay_frames = llround(ft->delay_ms * 1e-3 * s->bench.frame_hz)};
        if (f->f[i].kind == SCEN_FAULT_DELAY && f->act[i].delay_frames >= FAULTS_DELAY_FRAMES)
            return hb_err_set(e, -EINVAL,
                               "[fault.%s] delay_ms = %g: longer than the delay line (%d "
                               "frames, %g ms at %u Hz)",
                               f->f[i].name, f->f[i].delay_ms, FAULTS_DELAY_FRAMES - 1,
                               (FAULTS_DELAY_FRAMES - 1) * 1e3 / s->bench.frame_hz,
                               s->bench.frame_hz);
    }
    return 0;
}

static bool active(const struct faults *f, int i, int64_t k)
{
    return k >= f->start[i] && k < f->end[i];
}

int faults_update(struct faults *f, int64_t k, struct faults_event *ev, int max)
{
    int n = 0;
    for (int i = 0; i < f->n; i++) {
        bool on = active(f, i, k), was = (f->s.active >> i) & 1;
        if (on == was)
            continue;
        f->s.active ^= 1u << i;
        if (n >= max)
            continue;
        const struct scen_fault *ft = &f->f[i];
        ev[n].index = i;
        ev[n].on = on;
        ev[n].value = f->act[i].value;
        snprintf(ev[n].text, sizeof ev[n].text, "fault %s (%s) %s", ft->name,
                 scenario_fault_kind_name(ft->kind), on ? "on" : "off");
        n++;
    }
    return n;
}

/* The i-th fault acting now, scheduled ones first, then the manual slots; NULL after
 * the last. */
static const struct faults_act *acting(const struct faults *f, int *i)
{
    for (; *i < f->n; (*i)++)
        if ((f->s.active >> *i) & 1)
            return &f->act[(*i)++];
    for (; *i < f->n + FAULTS_KINDS; (*i)++)
        if ((f->s.manual_on >> (*i - f->n)) & 1)
            return &f->s.manual[(*i)++ - f->n];
    return NULL;
}

void faults_cmd(const struct faults *f, int64_t k, const hil_cmd_t *in, hil_drive_t *out)
{
    out->tick = k;
    out->u_v = in->u_v;
    out->enable = in->enable;
    out->faults = in->enable ? 0 : HIL_FAULT_DRIVE_OFF;
    if (!(f->s.active | f->s.manual_on))
        return; /* nothing acts: the loop below would find no fault */
    const struct faults_act *a;
    for (int i = 0; (a = acting(f, &i));) {
        if (a->kind == SCEN_FAULT_COLLISION) {
            out->u_v = 0;
            out->faults |= HIL_FAULT_COLLISION;
        } else if (a->kind == SCEN_FAULT_SATURATION && fabs(out->u_v) > a->value) {
            out->u_v = out->u_v > 0 ? a->value : -a->value;
            out->faults |= HIL_FAULT_SATURATION;
        }
    }
}

static bool on_channel(const struct faults_act *a, int ch)
{
    return a->channel & (ch == MOTOR ? SCEN_CH_MOTOR : SCEN_CH_SCALE);
}

void faults_fb(struct faults *f, int64_t k, const hil_state_t *in, hil_fb_t *out)
{
    struct faults_state *s = &f->s;
    int64_t raw[2] = {in->motor_counts, in->scale_counts};
    /* The delay line always runs, so a delay that switches on has history. */
    int64_t *slot = f->line[k % FAULTS_DELAY_FRAMES];
    slot[MOTOR] = raw[MOTOR];
    slot[SCALE] = raw[SCALE];
    if (!s->have_prev) {
        for (int c = 0; c < 2; c++)
            s->prev_in[c] = s->prev_out[c] = raw[c];
        s->have_prev = 1;
    }
    out->tick = k;
    if (!(s->active | s->manual_on)) {
        /* Nothing acts: what the loop below does when acting() finds nothing. */
        for (int c = 0; c < 2; c++)
            s->prev_in[c] = raw[c], s->prev_out[c] = raw[c] - s->offset[c];
        out->motor_counts = s->prev_out[MOTOR];
        out->scale_counts = s->prev_out[SCALE];
        out->flags = 0;
        return;
    }
    int32_t flags = 0;
    int64_t val[2];
    for (int c = 0; c < 2; c++) {
        int64_t v = raw[c];
        bool lost = false, stuck = false, dropped = false;
        const struct faults_act *a;
        for (int i = 0; (a = acting(f, &i));) {
            if (!on_channel(a, c))
                continue;
            switch (a->kind) {
            case SCEN_FAULT_DELAY: {
                /* Before the first frame the sensor read what it read at frame 0. */
                int64_t src = k - a->delay_frames < 0 ? 0 : k - a->delay_frames;
                v = f->line[src % FAULTS_DELAY_FRAMES][c] - raw[c] + v;
                flags |= HIL_FAULT_DELAY;
                break;
            }
            case SCEN_FAULT_NOISE:
                v += llround(a->value / f->res_m[c] *
                             rng_gauss(f->seed, k,
                                       c == MOTOR ? RNG_STREAM_NOISE_MOTOR : RNG_STREAM_NOISE_SCALE));
                flags |= HIL_FAULT_NOISE;
                break;
            case SCEN_FAULT_DROPOUT:
                if (rng_uniform(f->seed, k, RNG_STREAM_DROPOUT + 16 * (uint32_t)c) < a->value)
                    dropped = true;
                break;
            case SCEN_FAULT_ENCODER_LOSS:
                lost = true;
                break;
            case SCEN_FAULT_STUCK:
                if (k == a->start)
                    s->frozen[c] = s->prev_out[c];
                stuck = true;
                break;
            default:
                break;
            }
        }
        if (lost) {
            /* No edges reach the counter: every count the encoder moves is lost. */
            s->offset[c] += raw[c] - s->prev_in[c];
            flags |= HIL_FAULT_ENC_LOSS;
        }
        s->prev_in[c] = raw[c];
        v -= s->offset[c];
        if (stuck) {
            v = s->frozen[c];
            flags |= HIL_FAULT_STUCK;
        } else if (dropped) {
            v = s->prev_out[c];
            flags |= HIL_FAULT_DROPOUT;
        }
        val[c] = v;
        s->prev_out[c] = v;
    }
    out->motor_counts = val[MOTOR];
    out->scale_counts = val[SCALE];
    out->flags = flags;
}

void faults_switches_get(const struct faults *f, struct faults_switches *out)
{
    out->active = f->s.active;
    out->manual_on = f->s.manual_on;
    for (uint32_t on = f->s.manual_on; on; on &= on - 1) {
        int i = __builtin_ctz(on);
        out->manual[i] = f->s.manual[i];
    }
}

void faults_switches_set(struct faults *f, const struct faults_switches *in)
{
    f->s.active = in->active;
    f->s.manual_on = in->manual_on;
    for (uint32_t on = in->manual_on; on; on &= on - 1) {
        int i = __builtin_ctz(on);
        f->s.manual[i] = in->manual[i];
    }
}
