/* The per-frame logic of ctrld, iod and faultd as libraries: trajectory, controller,
 * ADC and encoder interface, faults. Each against what it must do by construction. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ctrld/ctrl.h"
#include "motion/traj.h"
#include "faultd/faults.h"
#include "iod/ifmodel.h"
#include "scenario/scenario.h"
#include "tests/check.h"

static struct scenario S;

static int load(char **sets, int n)
{
    struct hb_err e;
    scenario_free(&S);
    if (scenario_load(&S, "scenarios/default.ini", sets, n, &e) < 0) {
        CHECK_FAIL("scenarios/default.ini: %s", e.msg);
        return -1;
    }
    return 0;
}

int main(void)
{
    CHECK_CASE("reciprocal trajectory: trapezoid of V, Ta, distance and dwell") {
        struct scen_motion m = {.profile = SCEN_PROFILE_RECIPROCAL, .start_s = 1, .distance_m = 0.01,
                                .velocity_mps = 0.005, .accel_time_s = 0.2, .dwell_s = 0.5,
                                .cycles = 2};
        struct traj t;
        traj_init(&t, &m, 0.05);
        double x, v, a;
        traj_eval(&t, 0.5, &x, &v, &a);
        CHECK(x == 0.05 && v == 0 && a == 0, "before the start: %g %g %g", x, v, a);
        traj_eval(&t, 1.1, &x, &v, &a); /* half-way up the ramp */
        CHECK_NEAR(v, 0.0025, 1e-12);
        CHECK_NEAR(a, 0.025, 1e-12);
        CHECK_NEAR(x, 0.05 + 0.5 * 0.025 * 0.01, 1e-12);
        traj_eval(&t, 2.0, &x, &v, &a); /* constant velocity */
        CHECK_NEAR(v, 0.005, 1e-12);
        CHECK(a == 0, "a %g", a);
        double move = 2 * 0.2 + (0.01 - 0.005 * 0.2) / 0.005; /* 2.2 s */
        traj_eval(&t, 1 + move + 0.25, &x, &v, &a);            /* dwell at the far end */
        CHECK_NEAR(x, 0.06, 1e-12);
        CHECK(v == 0, "v %g", v);
        traj_eval(&t, 1 + move + 0.5 + move / 2, &x, &v, &a); /* coming back */
        CHECK_NEAR(v, -0.005, 1e-12);
        traj_eval(&t, 1 + 2 * 2 * (move + 0.5) + 1, &x, &v, &a); /* after two cycles */
        CHECK_NEAR(x, 0.05, 1e-12);
        CHECK_NEAR(traj_end_s(&t), 1 + 4 * (move + 0.5), 1e-12);
    }
    CHECK_CASE("sine and step trajectories") {
        struct scen_motion m = {.profile = SCEN_PROFILE_SINE, .start_s = 0, .amplitude_m = 0.05,
                                .period_s = 2 * M_PI};
        struct traj t;
        traj_init(&t, &m, 0.075);
        double x, v, a;
        traj_eval(&t, M_PI / 2, &x, &v, &a);
        CHECK_NEAR(x, 0.125, 1e-12);
        CHECK_NEAR(v, 0, 1e-12);
        CHECK_NEAR(a, -0.05, 1e-12);
        m = (struct scen_motion){.profile = SCEN_PROFILE_STEP, .start_s = 0.2, .step_m = 1e-4};
        traj_init(&t, &m, 0.075);
        traj_eval(&t, 0.19, &x, &v, &a);
        CHECK(x == 0.075, "before %g", x);
        traj_eval(&t, 0.2, &x, &v, &a);
        CHECK_NEAR(x, 0.0751, 1e-15);
    }

    CHECK_CASE("controller: enables at the first feedback, holds between servo cycles, "
               "saturates at u_max") {
        if (load((char *[]){"controller.servo_frames=4", "controller.u_max_v=2"}, 2) < 0)
            break;
        struct ctrl c;
        struct hb_err e;
        ctrl_init(&c, &S, &e);
        hil_ctrl_t msg;
        struct ctrl_out o = {.msg = &msg};
        ctrl_step(&c, 0, NULL, &o);
        CHECK(!o.enable && o.u_v == 0, "no feedback: disabled");
        int64_t counts = (int64_t)(0.075 / c.motor_res_m);
        struct ctrl_fb fb = {counts, (int64_t)(0.075 / c.scale_res_m), 0};
        ctrl_step(&c, 4, &fb, &o);
        CHECK(o.enable && c.s.x_start == counts * c.motor_res_m, "started at the reading");
        /* A large error: the output saturates. */
        fb.motor_counts = counts - (int64_t)(0.001 / c.motor_res_m);
        ctrl_step(&c, 8, &fb, &o);
        CHECK(o.u_v == 2.0, "saturated at +2 V: %g", o.u_v);
        fb.motor_counts = counts;
        ctrl_step(&c, 9, &fb, &o); /* not a servo frame: held */
        CHECK(o.u_v == 2.0, "held between servo cycles: %g", o.u_v);
        fb.motor_counts = counts + (int64_t)(0.001 / c.motor_res_m);
        ctrl_step(&c, 12, &fb, &o);
        CHECK(o.u_v == -2.0, "saturated at -2 V: %g", o.u_v);
    }
    CHECK_CASE("controller: the following-error limit kills the loop for good") {
        if (load((char *[]){"controller.fe_limit_m=0.001"}, 1) < 0)
            break;
        struct ctrl c;
        struct hb_err e;
        ctrl_init(&c, &S, &e);
        hil_ctrl_t msg;
        struct ctrl_out o = {.msg = &msg};
        int64_t counts = (int64_t)(0.075 / c.motor_res_m);
        struct ctrl_fb fb = {counts, 0, 0};
        ctrl_step(&c, 2, &fb, &o);
        fb.motor_counts = counts + (int64_t)(0.0009 / c.motor_res_m);
        ctrl_step(&c, 4, &fb, &o);
        CHECK(!o.killed_now && o.enable, "0.9 mm: still running");
        fb.motor_counts = counts + (int64_t)(0.0011 / c.motor_res_m);
        ctrl_step(&c, 6, &fb, &o);
        CHECK(o.killed_now && !o.enable && o.u_v == 0 && o.msg->killed, "1.1 mm: killed");
        fb.motor_counts = counts;
        ctrl_step(&c, 8, &fb, &o);
        CHECK(!o.enable && !o.killed_now && o.msg->killed, "stays killed");
    }
    CHECK_CASE("controller: semi-closed uses the motor encoder, full-closed the scale") {
        double fe[2];
        for (int full = 0; full < 2; full++) {
            if (load((char *[]){full ? "controller.loop=full" : "controller.loop=semi"}, 1) < 0)
                break;
            struct ctrl c;
            struct hb_err e;
            ctrl_init(&c, &S, &e);
            hil_ctrl_t msg;
            struct ctrl_out o = {.msg = &msg};
            int64_t mc = (int64_t)(0.075 / c.motor_res_m), sc = (int64_t)(0.075 / c.scale_res_m);
            struct ctrl_fb fb = {mc, sc, 0};
            ctrl_step(&c, 2, &fb, &o);
            fb.scale_counts = sc - 10; /* the table 10 um behind, the motor where it was */
            ctrl_step(&c, 4, &fb, &o);
            fe[full] = o.msg->fe_m;
        }
        CHECK(fabs(fe[0]) < 1e-8, "semi sees no error: %g", fe[0]);
        CHECK_NEAR(fe[1], 10e-6, 1e-9);
    }

    CHECK_CASE("ADC: 16 bits over +-10 V, clipping flagged, noise deterministic") {
        if (load(NULL, 0) < 0)
            break;
        struct ifmodel m;
        ifmodel_init(&m, &S);
        int32_t fl = 0;
        double lsb = 20.0 / 65536;
        CHECK_NEAR(m.lsb_v, lsb, 1e-15);
        CHECK_NEAR(ifmodel_adc(&m, 1.0, 0, &fl), round(1.0 / lsb) * lsb, 1e-15);
        CHECK(fl == 0, "no clipping");
        double v = ifmodel_adc(&m, 12.0, 0, &fl);
        CHECK(fl & HIL_CMD_CLIPPED, "clipped");
        CHECK_NEAR(v, 32767 * lsb, 1e-12);
        load((char *[]){"iod.adc_noise_v=0.01"}, 1);
        ifmodel_init(&m, &S);
        double a = ifmodel_adc(&m, 0.5, 123, &fl), b = ifmodel_adc(&m, 0.5, 123, &fl);
        double sum = 0, sq = 0;
        for (int k = 0; k < 20000; k++) {
            double x = ifmodel_adc(&m, 0, k, &fl);
            sum += x;
            sq += x * x;
        }
        CHECK(a == b, "same tick, same noise");
        double sd = sqrt(sq / 20000 - (sum / 20000) * (sum / 20000));
        CHECK(fabs(sd - 0.01) < 0.01 * 0.05, "noise RMS %g, expected 0.01 within 5 %%", sd);
    }
    CHECK_CASE("encoder interface: 1 um counts, at most edge_rate/frame_hz edges a frame") {
        if (load(NULL, 0) < 0)
            break;
        struct ifmodel m;
        ifmodel_init(&m, &S);
        CHECK(m.max_edges == 8, "80 kHz / 10 kHz = 8 edges a frame: %lld", (long long)m.max_edges);
        hil_fb_t in = {.tick = 0, .motor_counts = 42, .scale_counts = 750000}, out;
        ifmodel_encoders(&m, &in, &out);
        CHECK(out.scale_counts == 75000 && out.motor_counts == 42, "0.1 um -> 1 um: %lld",
              (long long)out.scale_counts);
        in.scale_counts = 750000 + 79; /* 7.9 um in one frame: within the rate */
        ifmodel_encoders(&m, &in, &out);
        CHECK(out.scale_counts == 75007 && !(out.flags & HIL_FB_OVERSPEED), "floor: %lld",
              (long long)out.scale_counts);
        in.scale_counts = 750000 + 300; /* 30 um: 23 counts to go, 8 a frame */
        ifmodel_encoders(&m, &in, &out);
        CHECK(out.scale_counts == 75015 && (out.flags & HIL_FB_OVERSPEED), "limited: %lld",
              (long long)out.scale_counts);
        ifmodel_encoders(&m, &in, &out);
        ifmodel_encoders(&m, &in, &out);
        CHECK(out.scale_counts == 75030 && !(out.flags & HIL_FB_OVERSPEED), "caught up: %lld",
              (long long)out.scale_counts);
        in.scale_counts = -15; /* negative positions floor too */
        ifmodel_init(&m, &S);
        ifmodel_encoders(&m, &in, &out);
        CHECK(out.scale_counts == -2, "floor(-1.5) = -2: %lld", (long long)out.scale_counts);
    }

    CHECK_CASE("faults: collision zeroes and saturation limits the drive, on their ticks only") {
        if (load((char *[]){"fault.c.kind=collision", "fault.c.start_s=0.1", "fault.c.end_s=0.2",
                            "fault.s.kind=saturation", "fault.s.start_s=0.3", "fault.s.limit_v=2"},
                 6) < 0)
            break;
        static struct faults f;
        static int64_t line[FAULTS_DELAY_FRAMES][2];
        struct hb_err e;
        CHECK(faults_init(&f, &S, line, &e) == 0, "%s", e.msg);
        struct faults_event ev[4];
        hil_cmd_t cmd = {.u_v = 5, .enable = 1};
        hil_drive_t d;
        int on = 0, off = 0;
        for (int64_t k = 0; k < 4000; k++) {
            int n = faults_update(&f, k, ev, 4);
            for (int i = 0; i < n; i++) {
                on += ev[i].on;
                off += !ev[i].on;
            }
            faults_cmd(&f, k, &cmd, &d);
            if (k == 999)
                CHECK(d.u_v == 5 && !d.faults, "before the collision");
            if (k == 1000 || k == 1999)
                CHECK(d.u_v == 0 && (d.faults & HIL_FAULT_COLLISION), "collision at %lld", (long long)k);
            if (k == 2000)
                CHECK(d.u_v == 5, "after the collision");
            if (k == 3500)
                CHECK(d.u_v == 2 && (d.faults & HIL_FAULT_SATURATION), "saturated: %g", d.u_v);
        }
        CHECK(on == 2 && off == 1, "events on %d off %d", on, off);
    }
    CHECK_CASE("faults: encoder loss stops the counters; the lost edges stay lost") {
        if (load((char *[]){"fault.l.kind=encoder_loss", "fault.l.start_s=0.01", "fault.l.end_s=0.02"},
                 3) < 0)
            break;
        static struct faults f;
        static int64_t line[FAULTS_DELAY_FRAMES][2];
        struct hb_err e;
        faults_init(&f, &S, line, &e);
        struct faults_event ev[4];
        hil_fb_t fb;
        for (int64_t k = 0; k < 300; k++) {
            hil_state_t st = {.tick = k, .motor_counts = 1000 + 3 * k, .scale_counts = 500 + 2 * k};
            faults_update(&f, k, ev, 4);
            faults_fb(&f, k, &st, &fb);
            if (k == 99)
                CHECK(fb.motor_counts == 1297 && !fb.flags, "before the fault: %lld",
                      (long long)fb.motor_counts);
            if (k == 150)
                CHECK(fb.motor_counts == 1297 && fb.scale_counts == 698 && (fb.flags & HIL_FAULT_ENC_LOSS),
                      "frozen: %lld %lld", (long long)fb.motor_counts, (long long)fb.scale_counts);
            if (k == 250)
                CHECK(fb.motor_counts == 1000 + 3 * 250 - 3 * 100 && fb.scale_counts == 500 + 500 - 2 * 100,
                      "moving again, the 100 frames of the loss lost: %lld %lld", (long long)fb.motor_counts,
                      (long long)fb.scale_counts);
        }
    }
    CHECK_CASE("faults: a delay of d frames outputs the reading of d frames ago, on its channel") {
        if (load((char *[]){"fault.d.kind=delay", "fault.d.delay_ms=2.5"}, 2) < 0)
            break;
        static struct faults f;
        static int64_t line[FAULTS_DELAY_FRAMES][2];
        struct hb_err e;
        faults_init(&f, &S, line, &e);
        CHECK(f.act[0].delay_frames == 25 && f.f[0].channel == SCEN_CH_SCALE, "25 frames, scale");
        struct faults_event ev[4];
        hil_fb_t fb;
        int bad = 0;
        for (int64_t k = 0; k < 200; k++) {
            hil_state_t st = {.tick = k, .motor_counts = 7 * k, .scale_counts = 11 * k};
            faults_update(&f, k, ev, 4);
            faults_fb(&f, k, &st, &fb);
            int64_t want = k >= 25 ? 11 * (k - 25) : 0;
            bad += fb.scale_counts != want || fb.motor_counts != 7 * k;
        }
        CHECK(bad == 0, "%d frames wrong", bad);
    }
    CHECK_CASE("faults: dropouts repeat the last value at the set rate; stuck holds it; noise "
               "has its sigma") {
        if (load((char *[]){"fault.p.kind=dropout", "fault.p.p=0.2", "fault.p.channel=motor",
                            "fault.p.end_s=1"},
                 4) < 0)
            break;
        static struct faults f;
        static int64_t line[FAULTS_DELAY_FRAMES][2];
        struct hb_err e;
        faults_init(&f, &S, line, &e);
        struct faults_event ev[4];
        hil_fb_t fb;
        int rep = 0;
        for (int64_t k = 0; k < 10000; k++) {
            hil_state_t st = {.tick = k, .motor_counts = k, .scale_counts = k};
            faults_update(&f, k, ev, 4);
            faults_fb(&f, k, &st, &fb);
            rep += fb.motor_counts != k;
            if (fb.scale_counts != k)
                rep += 100000;
        }
        CHECK(fabs(rep / 10000.0 - 0.2) < 0.02, "dropped fraction %g, expected 0.2", rep / 10000.0);
        load((char *[]){"fault.s.kind=stuck", "fault.s.start_s=0.01"}, 2);
        faults_init(&f, &S, line, &e);
        for (int64_t k = 0; k < 300; k++) {
            hil_state_t st = {.tick = k, .motor_counts = k, .scale_counts = 2 * k};
            faults_update(&f, k, ev, 4);
            faults_fb(&f, k, &st, &fb);
        }
        CHECK(fb.motor_counts == 99 && fb.scale_counts == 198, "stuck at the value before: %lld %lld",
              (long long)fb.motor_counts, (long long)fb.scale_counts);
        load((char *[]){"fault.n.kind=noise", "fault.n.sigma_m=1e-6", "fault.n.channel=scale"}, 3);
        faults_init(&f, &S, line, &e);
        double sq = 0;
        for (int64_t k = 0; k < 20000; k++) {
            hil_state_t st = {.tick = k, .motor_counts = 0, .scale_counts = 0};
            faults_update(&f, k, ev, 4);
            faults_fb(&f, k, &st, &fb);
            sq += (double)fb.scale_counts * fb.scale_counts;
        }
        double sd = sqrt(sq / 20000) * S.plant.scale_res_m;
        CHECK(fabs(sd - 1e-6) < 0.05e-6, "noise RMS %g m, expected 1e-6 within 5 %%", sd);
    }
    scenario_free(&S);
    return check_done();
}
