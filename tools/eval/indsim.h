/* indsim: "measured" records of a ball-screw feed-drive axis from a simulator written
 * independently of plant/, for testing hil doctor against physics and numerics it did
 * not write. Nothing here calls plant/, loop/ or ctrld/; the equations come from the
 * paper (Kim, Kim, Lee 2019, section 2.2-2.3, Table 1) and from the params file's key
 * definitions, and they are written down here. tools/eval/indsim.md has the longer
 * story and the command lines.
 *
 * The model (SI units; positions are table-equivalent metres, motor angle * lead / 2 pi):
 *   one lumped mass M (rotor, screw, table: paper eq. 1) moving at the motor position xm:
 *     M xm'' = Fd - Ff(v, z) - F0 + Fcog,          v = xm'
 *     Fd   = clip(u, +-10 V) * kt * 2 pi / lead      (eq. 2; the drive clips)
 *     Fcog = A sin(2 pi n xm / lead + phase)         (cogging, on the motor)
 *     F0   = offset_force_n, opposing +x
 *   Friction per direction (pos: v > 0, neg: v < 0), magnitudes of the file's numbers:
 *     g(v) = Fc + (Fs - Fc) exp(-|v / vs|)           (the Stribeck curve, eq. 3)
 *     Ff   = mu v + [friction law built on g(v), below]
 *   The table is a quasi-static function of the motor (eq. 9; the screw and the
 *   coupling are massless springs, so their wind-up follows the force instantly):
 *     f    = Fd + Fcog                               (the force the screw transmits)
 *     s    = xm - f [C1 (Lt - xt) + C2]              (screw end; xt appears on both sides)
 *     nut  = play(s): the nut stays put while s is inside the gap +-b/2 around it and
 *            is pushed along by the side of the gap otherwise (starts centred)
 *     xt   = nut + A_le sin(2 pi nut / P + phase)    (lead error, of the absolute nut
 *                                                     position: at rest xt = x0 + A_le ...)
 *   solved by fixed-point iteration (contraction |f C1| ~ 1e-5, converges in 2-3 steps).
 *   The mass does not see the gap: the model lumps all inertia and friction on one body,
 *   as eq. 1 does, and the play only shifts where the table is.
 *
 * Friction laws (--friction):
 *   lugre  (default) dz/dt = v - sigma0 |v| z / g(v),  Ff = sigma0 z + sigma1 dz/dt + mu v.
 *          sigma0 = (largest break-away force) / z_break, z_break = 0.1 um by default, so
 *          the pre-sliding displacement stays well below a micrometre; sigma1 =
 *          2 zeta sqrt(sigma0 M), zeta = 1: the bristle-plus-mass oscillator is critically
 *          damped for small deflections, so it does not ring at reversals. In steady
 *          sliding dz/dt = 0 and Ff = g + mu v; at each start and reversal the friction
 *          builds up over the pre-sliding distance and the bristle damping, so a record
 *          replayed open loop through a Coulomb/Stribeck model drifts by tens of um over
 *          a few reversals (indsim.md has the numbers).
 *          g is floored at 2 % of the break-away force: with Coulomb off the Stribeck term
 *          alone decays to zero at speed and z/g would make the ODE infinitely stiff.
 *   tanh   Ff = mu v + tanh(v / eps) g(v), eps = 1 um/s: a force F below break-away
 *          makes the axis creep at v = eps atanh(F / Fs) (0.55 um/s at half of Fs).
 *   switch Karnopp stick band |v| < dv (dv = 10 um/s): inside it, while the other forces
 *          Fe = Fd - F0 + Fcog stay within the break-away forces, friction holds the
 *          axis (Ff = Fe + M v / tau, tau = 0.1 ms, which also bleeds off the small
 *          velocity the band was entered with); above break-away Ff = +-break-away.
 *          Outside the band Ff = sign(v) g(v) + mu v.
 *   The project's plant uses a fixed-step 2nd-order scheme with exact stick events; none
 *   of these is that.
 *
 * Integrator: GSL odeiv2 with an adaptive embedded Runge-Kutta pair (rkf45 by default,
 * --stepper), absolute error control per component (position 1e-12 m, velocity 1e-10 m/s,
 * bristle 1e-13 m per step, times tol_scale), state (xm, v, z). The command is a zero-order
 * hold: each sample period is integrated on its own with the driver reset at the boundary (the
 * force jumps there). The play is advanced after every accepted step and, when the
 * velocity changes sign inside a step, at the turning point (linear velocity, exact for
 * constant acceleration), so reversals between samples are not missed.
 *
 * Controller (--controller), run at the sample rate (or at --ctrl-hz, a whole fraction of
 * it: the command is then held for rate / ctrl_hz samples, as a controller slower than the
 * DAQ's clock holds it) on the quantised, noisy motor encoder (semi-closed loop; ctrld
 * can close its position loop on the scale instead), output clipped to +-10 V:
 *   pid  (default) PID on the position error, the derivative on the measurement through a
 *        first-order filter, plus velocity feedforward (Kd + mu/Kf) v_ref and
 *        acceleration feedforward M a_ref / Kf (Kf = kt 2 pi / lead). Gains place a
 *        triple closed-loop pole at 2 pi * bw (bw = 20 Hz). No friction feedforward, so
 *        each reversal leaves a quadrant glitch (about 27 um on the default sine).
 *   ppi  P position loop -> PI velocity loop on a first-order filtered difference, no
 *        feedforward (following error ~ v / Kp: hundreds of um on the default sine).
 *   pd   u = kp kv (x_ref - q) - kv dq_est, the EMPS benchmark's structure.
 *   ctrld the structure ctrld/ctrl.h's opening comment documents for the bench's
 *        controller (written from that comment, not from its code), with its gains
 *        (struct indsim_ctrld): every servo_frames samples (T = servo_frames / rate)
 *          v_raw = (q - q_prev) / T,  v_fb = v_raw, or first-order filtered with time
 *                  constant vel_filter_s (v_fb += (1 - exp(-T / tau)) (v_raw - v_fb))
 *          v_cmd = kp (x_ref - x_fb) + kvff v_ref         x_fb = q (loop semi) or the
 *                                                           scale reading (loop full)
 *          u     = kv (v_cmd - v_fb) + kv ki I + kaff a_ref, clipped to +-10 V
 *          I    += (v_cmd - v_fb) T after the output (forward Euler), skipped while the
 *                  output is clipped in the direction the step would push it (the header
 *                  documents no anti-windup; conditional integration is our choice)
 *        and held in between (--ctrl-hz: none, or rate / servo_frames). The loop starts
 *        at row 0 with the readings at rest (q_prev = q, I = 0). No following-error
 *        kill.
 *        Steady state on a ramp x_ref = x0 + v t: I takes the friction, v_fb = v_cmd =
 *        v, so x_ref - x_fb = (1 - kvff) v / kp.
 *   The command passes a 16-bit ADC (+-10 V) with 2 mV Gaussian input noise; the record
 *   holds what the drive saw.
 *
 * Reference: a profile built from the options (indsim_profile_new), or a file
 * (indsim_ref_load: t_s,x_ref_m,v_ref_mps,a_ref_mps2 at the sample rate from t_s = 0)
 * that sets the record's length and the start (x0_m = its first x_ref_m, at rest).
 *
 * Measurement: motor = floor((xm + n_m) / res_m) * res_m, res_m = lead / counts_per_rev,
 * n_m ~ 2 nm; scale = floor((xt(t - d) + n_s) / scale_res) * scale_res, n_s ~ 20 nm, d the
 * feedback delay (before t = 0 the start position). The noise is the interpolation jitter
 * ahead of the counter, so readings stay on the counter's grid. quantisation = off drops
 * the floor. All noise is a pure function of (seed, sample, stream) (common/rng.h).
 *
 * Timing (docs/doctor.md section 1): row k holds t_k, the command applied over
 * [t_k, t_k + dt) and the positions read at t_k before that command acts (so after the
 * previous command's force); row 0 holds the readings at rest. The physics runs on the
 * nominal grid t_k = k dt; the written t_s carries --jitter-ns of timestamp jitter (no
 * drift), as a real DAQ's timestamps do; row 0's is exactly 0, the DAQ's origin.
 *
 * Preset emps is a STAND-IN for the public EMPS record (Janot, Gautier, Brunot 2019), not
 * the real data: the published grey-box model (gtau 35.15 N/V, M 95.1089 kg, Fv 203.5034
 * N s/m, Fc 20.3935 N, OF -3.1648 N) under a PD loop at 1 kHz, only the motor measured.
 *
 *     struct indsim_opts o = indsim_defaults();
 *     o.rate_hz = 1000;
 *     struct hb_err e = {0};
 *     int64_t rows = indsim_run(&o, "measured.csv", &e);
 *     if (rows < 0)
 *         fprintf(stderr, "indsim: %s\n", e.msg);
 *
 * Single-threaded; everything is allocated before the sample loop. indsim_axis_new turns
 * GSL's abort-on-error handler off, process-wide, so that integration failures come back
 * as return codes.
 */
#ifndef HIL_TOOLS_EVAL_INDSIM_H
#define HIL_TOOLS_EVAL_INDSIM_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "common/err.h"

/* The physical truth: every key of a params file (params/paper.ini's format). */
struct indsim_truth {
    /* [drive] */
    double kt_nm_per_v, lead_m;
    /* [mechanics] */
    double mass_kg, stroke_m, x0_m;
    bool endstops; /* read and written back; the simulator refuses profiles that would
                      reach the stops instead of simulating them */
    /* [friction] */
    bool coulomb, stribeck, viscous, friction_asymmetry;
    double fc_pos_n, fc_neg_n, fs_pos_n, fs_neg_n, vs_pos_mps, vs_neg_mps;
    double muv_pos_nspm, muv_neg_nspm;
    /* [deflection] */
    bool compliance;
    double c1_per_n, c2_m_per_n, lt_m;
    /* [encoders] */
    bool quantisation;
    long motor_counts_per_rev;
    double scale_res_m;
    /* [effects] */
    bool backlash;
    double backlash_m;
    bool cogging;
    double cogging_n, cogging_per_rev, cogging_phase_rad;
    bool lead_error;
    double lead_error_m, lead_error_period_m, lead_error_phase_rad;
    bool offset_force;
    double offset_force_n;
    bool feedback_delay;
    double scale_delay_s;
};

enum indsim_friction { INDSIM_FRICTION_LUGRE, INDSIM_FRICTION_TANH, INDSIM_FRICTION_SWITCH };
enum indsim_controller { INDSIM_CTRL_PID, INDSIM_CTRL_PPI, INDSIM_CTRL_PD, INDSIM_CTRL_CTRLD };
/* ctrld's position feedback: the motor encoder or the linear scale. */
enum indsim_loop { INDSIM_LOOP_SEMI, INDSIM_LOOP_FULL };

/* The ctrld controller's gains and timing (ctrld/ctrl.h's names and units). */
struct indsim_ctrld {
    double kp;           /* position loop, 1/s */
    double kv;           /* velocity loop, V/(m/s) */
    double ki;           /* velocity loop integral, 1/s (the integral's gain is kv ki) */
    double kvff;         /* velocity feedforward, 1 */
    double kaff;         /* acceleration feedforward, V/(m/s^2) */
    double vel_filter_s; /* velocity feedback's first-order filter; 0: none */
    int servo_frames;    /* samples per servo cycle, >= 1 */
    enum indsim_loop loop;
};
enum indsim_profile {
    INDSIM_PROFILE_SINE,
    INDSIM_PROFILE_TRAPEZOID,
    INDSIM_PROFILE_MULTI,
    INDSIM_PROFILE_EMPS
};
/* Both sensors, or only the motor: no x_table_m column, empty fields, or a copy of x_motor_m.
 */
enum indsim_sensors {
    INDSIM_SENSORS_BOTH,
    INDSIM_ONE_NONE,
    INDSIM_ONE_EMPTY,
    INDSIM_ONE_EQUAL
};
enum indsim_preset { INDSIM_PRESET_PAPER, INDSIM_PRESET_EMPS };
enum indsim_jitter { INDSIM_JITTER_GAUSS, INDSIM_JITTER_UNIFORM };
enum indsim_stepper { INDSIM_STEP_RKF45, INDSIM_STEP_RKCK, INDSIM_STEP_RK8PD };

#define INDSIM_MAX_SETS 64
#define INDSIM_MAX_SPEEDS 16

struct indsim_opts {
    /* The truth: truth_path (NULL: params/paper.ini, or the built-in EMPS truth under
     * preset emps), then the sets[] ("key=value", bare params keys) in order. */
    enum indsim_preset preset;
    const char *truth_path;
    const char *sets[INDSIM_MAX_SETS];
    int nsets;

    double rate_hz;    /* 500 .. 100000 */
    double duration_s; /* rows = round(duration_s * rate_hz) */
    uint64_t seed;

    enum indsim_friction friction;
    double lugre_z_break_m; /* pre-sliding displacement at the break-away force */
    double lugre_zeta;      /* bristle damping ratio: sigma1 = 2 zeta sqrt(sigma0 M) */
    double tanh_eps_mps;
    double switch_dv_mps, switch_tau_s;
    enum indsim_stepper stepper;
    double tol_scale; /* multiplies the per-step error tolerances (1; tests use less) */

    enum indsim_controller controller;
    double ctrl_hz;      /* the controller's rate: rate_hz / ctrl_hz must be a whole number
                            (0: the sample rate) */
    double bw_hz;        /* pid/ppi/pd closed-loop bandwidth; limited to ctrl_hz / 25 */
    bool feedforward;    /* pid only */
    double pd_kp, pd_kv; /* pd: 1/s and V s/m; 0: from bw_hz with damping 0.7 */
    struct indsim_ctrld ctrld;

    /* A reference file (indsim_ref_load) instead of the profile; NULL: the profile. It
     * sets the number of rows (duration_s is not used) and x0_m. */
    const char *ref_path;
    /* Append x_table_true_m, the exact table position at t_k (no noise, quantisation or
     * delay), to every row. */
    bool true_table;

    enum indsim_profile profile;
    double amplitude_m, period_s, start_s; /* sine */
    double distance_m;                     /* trapezoid: stroke of each move */
    double speeds_mps[INDSIM_MAX_SPEEDS];  /* trapezoid, emps */
    int nspeeds;
    double accel_mps2, dwell_s; /* trapezoid, multi, emps moves */

    enum indsim_sensors sensors;
    double motor_noise_m, scale_noise_m; /* RMS */
    double adc_noise_v;                  /* RMS at the drive's input */
    int adc_bits;                        /* 0: no command quantisation */
    double jitter_ns;                    /* Gaussian RMS, or uniform half-width */
    enum indsim_jitter jitter;

    double emps_fc_asym; /* emps truth: Fc+ = Fc (1 + a), |Fc-| = Fc (1 - a); 0: symmetric */
};

/* Defaults: the paper axis (params/paper.ini), 10 kHz, 30 s, seed 1, LuGre, PID at 20 Hz,
 * the 5 mm / 1 s sine from 0.1 s, both sensors, 2 nm / 20 nm / 2 mV noise, 16-bit ADC,
 * no jitter; ctrld's gains the bench's (kp 70.63, kv 200, ki 51.53, kvff 0.7995, kaff 0,
 * no velocity filter, servo_frames 2, semi-closed loop). */
struct indsim_opts indsim_defaults(void);

/* Applies a preset's options on top of *o ("paper": indsim_defaults(); "emps": 1 kHz,
 * 25 s, PD (kp 160 1/s, kv 243 V s/m), profile emps, one sensor (no column), 30 ns
 * jitter, 0.2 um motor noise, the EMPS truth). Returns 0 or -EINVAL naming the preset. */
int indsim_preset(struct indsim_opts *o, const char *name, struct hb_err *e);

/* The EMPS stand-in's truth (emps_fc_asym as in indsim_opts). */
void indsim_truth_emps(struct indsim_truth *t, double fc_asym);

/* Loads a params file into *t: every key must be known and in its section, every value
 * well formed, every key present. Returns 0, -ENOENT, -EINVAL (message with path:line
 * and the key). */
int indsim_truth_load(struct indsim_truth *t, const char *path, struct hb_err *e);

/* Applies one "key=value" override (a bare params key). Returns 0 or -EINVAL naming the
 * key or value. */
int indsim_truth_set(struct indsim_truth *t, const char *assignment, struct hb_err *e);

/* Checks ranges and combinations the simulator needs. Returns 0 or -EINVAL naming the key. */
int indsim_truth_check(const struct indsim_truth *t, struct hb_err *e);

/* The truth *o describes: preset or file, then the overrides, then the check. Returns 0 or
 * a negative errno with the message in e. */
int indsim_truth_resolve(const struct indsim_opts *o, struct indsim_truth *t,
                         struct hb_err *e);

/* Writes *t as a complete params file in params/paper.ini's format, with `comment` as
 * its opening comment (may be NULL). Returns 0 or -errno (message names the path). */
int indsim_truth_write(const struct indsim_truth *t, const char *path, const char *comment,
                       struct hb_err *e);

/* The axis alone, for tests and for indsim_run: a ZOH command per sample period. */
struct indsim_axis;

struct indsim_state {
    int64_t k;        /* samples advanced */
    double t_s;       /* k / rate */
    double x_motor_m; /* exact, unquantised */
    double v_mps;
    double z_m;       /* LuGre bristle; 0 otherwise */
    double x_table_m; /* exact, now */
    double x_scale_m; /* exact table position the scale reports now (delayed) */
    double nut_m;
    double force_n;           /* f = Fd + Fcog at the last evaluation */
    uint64_t steps, rejected; /* accepted and rejected integrator steps so far */
};

/* Builds an axis at rest at x0_m for truth *t, sampled at o->rate_hz, with o's friction
 * law, its constants and the stepper. *t is copied. Returns 0, -EINVAL (a value the
 * axis cannot use, named), -ENOMEM. */
int indsim_axis_new(struct indsim_axis **out, const struct indsim_truth *t,
                    const struct indsim_opts *o, struct hb_err *e);

/* Holds command u_v (volts, clipped to +-10 by the drive) for one sample period.
 * Returns 0, or -ERANGE when the motor leaves the stroke by more than 1 mm (an unstable
 * loop), -ETIMEDOUT when the integrator needs over 10^6 steps in one period, -EIO when
 * GSL fails; the message says when. */
int indsim_axis_advance(struct indsim_axis *a, double u_v, struct hb_err *e);

void indsim_axis_state(const struct indsim_axis *a, struct indsim_state *st);

/* The encoder readings at the current sample k: quantised per the truth, with o's noise
 * (seeded by o->seed and k). */
void indsim_axis_read(const struct indsim_axis *a, const struct indsim_opts *o, double *motor_m,
                      double *scale_m);

/* The axis's per-step local error tolerances (tests derive their bounds from them). */
void indsim_axis_tolerances(const struct indsim_axis *a, double *x_m, double *v_mps,
                            double *z_m);

void indsim_axis_free(struct indsim_axis *a);

/* What a run did, for the command's summary. */
struct indsim_stats {
    int64_t rows;
    double fe_peak_m, fe_rms_m; /* x_ref - position feedback (the motor reading; the
                                   scale's under ctrld's full loop), after the profile
                                   starts (from row 0 with a reference file) */
    double u_peak_v;
    int64_t saturated;     /* samples with |u| at the 10 V limit */
    double stuck_fraction; /* fraction of samples with |v| < 10 um/s */
    uint64_t steps, rejected;
};

/* Simulates the closed loop and writes the record to csv_path (through csv_path.part,
 * renamed at the end, so a failed run leaves no truncated record): t_s, u_V, x_motor_m,
 * x_table_m (per sensors), x_ref_m, and x_table_true_m with true_table. Returns the number
 * of rows written, or a negative errno with a message in e: -EINVAL (an option, a truth
 * value, a profile or reference leaving 0 .. stroke_m, a bad reference file), -ERANGE
 * (the loop went unstable), -EIO. */
int64_t indsim_run(const struct indsim_opts *o, const char *csv_path, struct hb_err *e);

/* indsim_run, also filling *st (may be NULL). */
int64_t indsim_run_stats(const struct indsim_opts *o, const char *csv_path,
                         struct indsim_stats *st, struct hb_err *e);

/* The reference at t: position, velocity, acceleration. The profile is built from o and
 * the truth's x0_m; returns 0 or -EINVAL (a profile option out of range, or the profile
 * leaving 0 .. stroke_m, with the extreme it reaches). For tests and plots. */
struct indsim_profile_plan;
int indsim_profile_new(struct indsim_profile_plan **out, const struct indsim_opts *o,
                       const struct indsim_truth *t, struct hb_err *e);
void indsim_profile_at(struct indsim_profile_plan *p, double t_s, double *x_m, double *v_mps,
                       double *a_mps2);
void indsim_profile_free(struct indsim_profile_plan *p);

/* A reference read from a file: row k is the reference at t_k = k / rate_hz. */
struct indsim_ref {
    int64_t n;
    double *x_m, *v_mps, *a_mps2;
};

/* Reads a reference CSV: a header naming t_s, x_ref_m, v_ref_mps and a_ref_mps2 (in any
 * order; other columns are ignored), then one row per sample, t_s = k / rate_hz from 0
 * (within 1e-3 of a period), every field a finite number; empty lines only at the end.
 * Returns 0, -ENOENT or another -errno (cannot open), -EINVAL (the message names
 * path:line and the column), -ENOMEM. */
int indsim_ref_load(struct indsim_ref **out, const char *path, double rate_hz,
                    struct hb_err *e);
void indsim_ref_free(struct indsim_ref *r);

#endif
