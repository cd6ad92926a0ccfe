/* The rigid-mass plant stage: the axis as one mass with viscous friction.
 *
 *     m dv/dt = Kt 2 pi / Lb * u - mu_v v,   dx/dt = v
 *
 * integrated with semi-implicit Euler at plant_hz. It reads the scenario's [plant]
 * mass_kg, kt_nm_per_v, lead_m, muv_pos_nspm (used for both directions, whatever
 * the viscous switch says), x0_m, motor_counts_per_rev and scale_res_m, and nothing
 * else of plant/: no Stribeck or Coulomb friction, no deflection, no end stops, and
 * the motor and the table are one body. It is here to show the stage contract
 * (node/stage.h): written without plant/, it takes plantd's place in the topology and
 * runs in the bench unchanged, restarts after kill -9 included. */
#include <math.h>

#include "examples/rigidd/stage.h"

static int init(struct stage *st, const struct scenario *s, struct stage_io *io,
                struct hb_err *e)
{
    struct rigid_stage *r = st->self;
    const struct plant_params *p = &s->plant;
    if (!(p->mass_kg > 0) || !(p->lead_m > 0) || p->motor_counts_per_rev < 1 ||
        !(p->scale_res_m > 0))
        return hb_err_set(e, -EINVAL, "rigidd: mass_kg, lead_m, motor_counts_per_rev and "
                                       "scale_res_m must be positive");
    int rc;
    if ((rc = r->in = stage_input(io, "drive", e)) < 0 ||
        (rc = r->out = stage_output(io, "state", e)) < 0)
        return rc;
    r->m = p->mass_kg;
    r->k_u = p->kt_nm_per_v * 2 * M_PI / p->lead_m;
    r->mu = p->muv_pos_nspm;
    r->motor_res = p->lead_m / (double)p->motor_counts_per_rev;
    r->scale_res = p->scale_res_m;
    r->dt = 1.0 / io->plant_hz;
    r->substeps = (int)(io->plant_hz / io->frame_hz);
    r->st.x = p->x0_m;
    r->st.v = 0;
    st->state = &r->st;
    st->state_size = sizeof r->st;
    return 0;
}

static int frames(void *self, struct stage_io *io, int64_t first, int64_t last)
{
    struct rigid_stage *r = self;
    for (int64_t k = first; k <= last; k++) {
        hil_drive_t d = {0};
        int rc = stage_read(io, r->in, k, &d);
        if (rc < 0)
            return rc;
        double f = d.enable ? r->k_u * d.u_v : 0, a = 0;
        for (int i = 0; i < r->substeps; i++) {
            a = (f - r->mu * r->st.v) / r->m;
            r->st.v += a * r->dt;
            r->st.x += r->st.v * r->dt;
        }
        hil_state_t s = {.tick = k,
                         .x_table_m = r->st.x,
                         .x_motor_m = r->st.x,
                         .v_mps = r->st.v,
                         .a_mps2 = a,
                         .f_drive_n = f,
                         .f_friction_n = r->mu * r->st.v,
                         .motor_counts = (int64_t)floor(r->st.x / r->motor_res),
                         .scale_counts = (int64_t)floor(r->st.x / r->scale_res)};
        if ((rc = stage_publish(io, r->out, k, &s)) < 0)
            return rc;
    }
    return 0;
}

const struct stage_ops rigid_stage_ops = {
    .name = "plantd", /* its place in the topology */
    .cpu = 0,
    .init = init,
    .npaths = 1,
    .path = {frames},
};
