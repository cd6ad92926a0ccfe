/* plant: the ball-screw feed-drive model of the paper (Kim, Kim, Lee 2019, section 2.2,
 * eqs. 1-11) with its encoder models, and the effects the discrepancy workflow adds.
 *
 * What it computes, per substep of dt_s (1/plant_hz, default 1/80000 s):
 *   eq. 2   u  = Vtc * Kt * 2 pi / Lb              drive force from the command voltage
 *   eq. 1   Ms * a = u - Ff(v) [- F_offset + F_cogging]   rigid-body motion of the motor
 *           (table-equivalent; the rotor is 86 % of Ms), which the motor encoder reads
 *   eq. 3   Ff = mu_v v + Fc + (Fs - Fc) exp(-|v / vs|), per direction; static friction
 *           (up to the break-away force) while the axis sticks
 * and per frame (plant_frame, after its substeps):
 *   eq. 9   delta_t = (Ms a + Ff) [C1 (Lt - x) + C2]   deflection of coupling and screw
 *           table position = motor position - delta_t: the wound-up screw makes the table
 *           trail the motor in the direction of the force (docs/model.md explains the
 *           sign and how it relates to the paper's "added to the motor position")
 *   encoders: motor counts = floor(x_motor / (Lb / counts_per_rev)),
 *             scale counts = floor(x_scale / scale_res) (x_scale delayed when
 *             feedback_delay is on).
 * Eq. 9 is quasi-static: delta_t follows the drive force at once. While the axis
 * sticks, the motor (the integrated coordinate) stands still and the table reading
 * moves by -C du when the force changes, and by nothing under a constant force. Against
 * an end stop it is the table that stands, and the motor winds by the force times C.
 * docs/model.md has every equation with its number, the units, the Ms derivation and the
 * integrator's order and error bound.
 *
 * Lifecycle: fill a struct plant_params (plant_params_default / _load / _apply), then
 * plant_init() once; then plant_frame() (or plant_step()) as often as wanted. Nothing
 * allocates: a struct plant lives wherever the caller puts it.
 *
 * Threads and processes: a struct plant belongs to one thread. The per-step functions
 * (plant_step, plant_frame) do no allocation, no system call, no printing, and read no
 * clock: the same inputs give bit-identical outputs. struct plant_state is plain data
 * without pointers: a daemon may checkpoint it by copying its bytes and restore it into
 * a plant initialised with the same parameters and step (shm/ckpt.h); the run then
 * continues bit-identically. The params functions (load, apply, write) are for start-up.
 *
 *     struct plant_params p;
 *     struct hb_err e;
 *     if (plant_params_load(&p, "params/paper.ini", &e) < 0) die(e.msg);
 *     struct plant pl;
 *     if (plant_init(&pl, &p, 1.0 / 80000, &e) < 0) die(e.msg);
 *     struct plant_out o;
 *     for (;;) plant_frame(&pl, u_v, enable, 8, &o);   // 10 kHz frames of 8 substeps
 */
#ifndef HIL_PLANT_PLANT_H
#define HIL_PLANT_PLANT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "common/conf.h"
#include "common/err.h"

/* ---------------------------------------------------------------------------------- */
/* Parameters                                                                         */
/* ---------------------------------------------------------------------------------- */

/* One index per params key: PLANT_KEY_<INI key name>. */
enum plant_key {
    PLANT_KEY_kt_nm_per_v,
    PLANT_KEY_lead_m,
    PLANT_KEY_mass_kg,
    PLANT_KEY_stroke_m,
    PLANT_KEY_x0_m,
    PLANT_KEY_endstops,
    PLANT_KEY_coulomb,
    PLANT_KEY_stribeck,
    PLANT_KEY_viscous,
    PLANT_KEY_friction_asymmetry,
    PLANT_KEY_fc_pos_n,
    PLANT_KEY_fc_neg_n,
    PLANT_KEY_fs_pos_n,
    PLANT_KEY_fs_neg_n,
    PLANT_KEY_vs_pos_mps,
    PLANT_KEY_vs_neg_mps,
    PLANT_KEY_muv_pos_nspm,
    PLANT_KEY_muv_neg_nspm,
    PLANT_KEY_compliance,
    PLANT_KEY_c1_per_n,
    PLANT_KEY_c2_m_per_n,
    PLANT_KEY_lt_m,
    PLANT_KEY_quantisation,
    PLANT_KEY_motor_counts_per_rev,
    PLANT_KEY_scale_res_m,
    PLANT_KEY_backlash,
    PLANT_KEY_backlash_m,
    PLANT_KEY_cogging,
    PLANT_KEY_cogging_n,
    PLANT_KEY_cogging_per_rev,
    PLANT_KEY_cogging_phase_rad,
    PLANT_KEY_lead_error,
    PLANT_KEY_lead_error_m,
    PLANT_KEY_lead_error_period_m,
    PLANT_KEY_lead_error_phase_rad,
    PLANT_KEY_offset_force,
    PLANT_KEY_offset_force_n,
    PLANT_KEY_feedback_delay,
    PLANT_KEY_scale_delay_s,
    PLANT_KEY_COUNT
};

/* As long as a conf origin, so "path:line" is never cut. */
#define PLANT_ORIGIN_LEN sizeof(((struct conf_entry *)0)->origin)

/* The model's parameters, SI units. Field names are the INI keys; params/paper.ini
 * documents each one and docs/model.md gives its role in the equations. Signs follow
 * Table 1 of the paper: the negative-direction fc/fs/vs are negative numbers. */
struct plant_params {
    /* [drive] eq. 2 */
    double kt_nm_per_v; /* torque per command volt of the servo drive, Kt */
    double lead_m;      /* ball-screw lead, Lb */
    /* [mechanics] eq. 1 */
    double mass_kg;  /* Ms: table-equivalent mass of all moving and rotating parts */
    double stroke_m; /* end stops at 0 and stroke_m (table position) */
    double x0_m;     /* table position at start */
    bool endstops;
    /* [friction] eq. 3, Table 1 */
    bool coulomb, stribeck, viscous, friction_asymmetry;
    double fc_pos_n, fc_neg_n;         /* Coulomb friction Fc per direction */
    double fs_pos_n, fs_neg_n;         /* break-away (static) friction Fs */
    double vs_pos_mps, vs_neg_mps;     /* Stribeck velocity vs (only |vs| is used) */
    double muv_pos_nspm, muv_neg_nspm; /* viscous coefficient mu_v */
    /* [deflection] eqs. 4-11 */
    bool compliance;
    double c1_per_n;   /* C1: screw compliance per metre of nut travel [m/N per m] */
    double c2_m_per_n; /* C2: position-independent compliance [m/N] */
    double lt_m;       /* Lt: travel length in eq. 9 */
    /* [encoders] */
    bool quantisation;
    int64_t motor_counts_per_rev; /* 2^20 for the SGM7J's 20-bit encoder */
    double scale_res_m;           /* linear-scale resolution, 0.1 um */
    /* [effects]: the discrepancy workflow's additions, all off in paper.ini */
    bool backlash;
    double backlash_m; /* lost motion between motor and table (play width) */
    bool cogging;
    double cogging_n;        /* amplitude of the cogging force ripple */
    int64_t cogging_per_rev; /* harmonics per motor revolution */
    double cogging_phase_rad;
    bool lead_error;
    double lead_error_m;        /* amplitude of the periodic table-position error */
    double lead_error_period_m; /* its period in table position (e.g. one lead) */
    double lead_error_phase_rad;
    bool offset_force;
    double offset_force_n; /* constant force on the table, opposing +x when positive */
    bool feedback_delay;
    double scale_delay_s; /* delay of the linear-scale reading */

    /* Where each value came from: "default", "path:line" or "--set ..." (conf origin). */
    char origin[PLANT_KEY_COUNT][PLANT_ORIGIN_LEN];
};

/* Fills p with the paper's values (identical to params/paper.ini) and origin "default".
 * Returns 0. */
int plant_params_default(struct plant_params *p);

/* plant_params_default(), then the file at path, then plant_params_check(). The file
 * has sections [drive] [mechanics] [friction] [deflection] [encoders] [effects]; each
 * key must stand in its own section. Returns 0, -ENOENT (cannot open), -EINVAL (syntax,
 * unknown key, key in the wrong section, malformed number, impossible value: the message
 * names file, line and key), -ENOMEM. */
int plant_params_load(struct plant_params *p, const char *path, struct hb_err *e);

/* Applies every not-yet-consumed entry of [section] of c on top of p (keys by name,
 * whatever group they belong to: a scenario's [plant] mass_kg = 80 or --set
 * plant.mass_kg=80), marks them used, then runs plant_params_check(). Entries another
 * reader consumed already (conf_find marks them, e.g. the scenario's `params` path) are
 * skipped. Returns 0 or -EINVAL (unknown key, malformed value, impossible value; the
 * message starts with the origin of the offending entry). */
int plant_params_apply(struct plant_params *p, struct conf *c, const char *section,
                       struct hb_err *e);

/* Rejects impossible values: mass, lead, stroke, Lt, Kt, resolutions <= 0; x0 outside
 * the stroke; |Fs| < |Fc| or a friction force of the wrong sign in either direction;
 * vs = 0; negative viscous coefficient; negative compliance anywhere on the stroke (when
 * compliance is on); negative backlash, cogging amplitude or delay; cogging_per_rev < 1;
 * a lead error that makes the table position non-monotone (2 pi A / period >= 1).
 * Returns 0 or -EINVAL with "origin: [section] key = value: what is wrong". */
int plant_params_check(const struct plant_params *p, struct hb_err *e);

/* plant_params_check(), and every number within the plausible range its key has in
 * plant/params.c (orders of magnitude around any feed drive: Kt 1e-5 .. 100 N m/V,
 * lead 0.1 mm .. 1 m, mass 1 g .. 100 t, ...), so that a typo such as 1e300 is
 * refused before a run instead of overflowing the integrator. hil run, replay and
 * doctor call it on the parameters a user gives; the plant itself (plant_init) and
 * fits that explore parameters do not. Returns 0 or -EINVAL with "origin: [section]
 * key = value: outside the plausible range lo .. hi". */
int plant_params_plausible(const struct plant_params *p, struct hb_err *e);

/* Writes a complete params file (every key, %.17g) that plant_params_load() reads back
 * to bit-identical values. Returns 0 or -EIO. */
int plant_params_write(const struct plant_params *p, FILE *f);

/* Origin of key (INI name) in p, or NULL for an unknown key. */
const char *plant_params_origin(const struct plant_params *p, const char *key);

/* INI name and section of a key index. */
const char *plant_key_name(enum plant_key k);
const char *plant_key_section(enum plant_key k);

/* ---------------------------------------------------------------------------------- */
/* Model                                                                              */
/* ---------------------------------------------------------------------------------- */

/* Feedback-delay line: one table position per plant_frame() call. The largest delay
 * it holds is PLANT_DELAY_MAX_FRAMES frame periods (51.0 ms at 10 kHz frames); a longer
 * scale_delay_s is clamped there and flagged with PLANT_FLAG_DELAY_CLAMPED. */
#define PLANT_DELAY_SLOTS 512
#define PLANT_DELAY_MAX_FRAMES (PLANT_DELAY_SLOTS - 2)

/* plant_out.flags. The first three equal HIL_STATE_* of msg/flags.h, so plantd copies
 * (flags & PLANT_FLAG_STATE_MASK) into the state message unchanged. */
#define PLANT_FLAG_STUCK 0x1  /* static friction holds the axis (v = 0) */
#define PLANT_FLAG_END_LO 0x2 /* table at the lower end stop (0) */
#define PLANT_FLAG_END_HI 0x4 /* table at the upper end stop (stroke_m) */
#define PLANT_FLAG_STATE_MASK 0x7
#define PLANT_FLAG_DELAY_CLAMPED 0x100 /* scale_delay_s beyond the delay line, clamped */

/* The whole dynamic state. Plain data: copy it byte by byte to checkpoint and restore.
 * Its layout is versioned like a file format: change PLANT_STATE_VERSION with it. */
#define PLANT_STATE_VERSION 1
struct plant_state {
    double x_m;    /* motor position, table-equivalent: the rigid-body coordinate of eq. 1 */
    double v_mps;  /* its velocity */
    double f_str;  /* Stribeck term of eq. 3 at v: (Fs - Fc) exp(-|v / vs|) [N], 0 where
                      it is below half an ulp of the friction force */
    double play_m; /* backlash play-operator output: nut position (screw side + play) */
    int64_t steps; /* substeps integrated since plant_init / plant_reset */
    int64_t frames;
    int32_t stuck;      /* 1 while static friction (or an end stop) holds the axis */
    int32_t stop;       /* -1 at the lower end stop, +1 at the upper, 0 elsewhere */
    int32_t dir;        /* direction of motion while not stuck: 0 positive, 1 negative */
    int32_t e_age;      /* substeps since f_str was last computed with exp() */
    int32_t delay_head; /* slot of the newest sample in delay_m */
    int32_t pad_;
    double delay_m[PLANT_DELAY_SLOTS]; /* table positions, one per frame, ring */
};
_Static_assert(sizeof(struct plant_state) == 4 * 8 + 2 * 8 + 6 * 4 + PLANT_DELAY_SLOTS * 8,
               "plant_state layout (PLANT_STATE_VERSION)");

/* Direction-dependent friction constants, precomputed by plant_init from the params
 * and the effect switches (index 0: v > 0, 1: v < 0). */
struct plant_dir {
    double fc;     /* Coulomb term of eq. 3, signed; 0 when coulomb is off */
    double ds;     /* Stribeck amplitude Fs - Fc, signed; 0 when stribeck is off */
    double mu;     /* viscous coefficient; 0 when viscous is off */
    double inv_vs; /* 1 / |vs| */
    double kdr;    /* d|v/vs| / dv = +-1/|vs| */
    double kq;     /* dFf/dv = mu + kq * (Stribeck term); kq = -kdr */
    double fbreak; /* signed break-away force: the sliding friction as v -> 0 */
    double r_skip; /* |v/vs| beyond which the Stribeck term is below half an ulp */
    double s_skip; /* |ds| exp(-r_skip): the Stribeck term's relevance bound [N] */
    /* step coefficients for the plant's dt (plant_init): 1 - q = omq - kqh * S,
     * d|v/vs| = hkdr * (Ms a) (1 - q) */
    double omq;  /* 1 - dt mu / (2 Ms) */
    double kqh;  /* dt kq / (2 Ms) */
    double hkdr; /* dt kdr / Ms */
};

struct plant {
    struct plant_params p;
    struct plant_state s;
    double dt_s;
    /* constants precomputed by plant_init */
    double k_u;              /* eq. 2: N per V, Kt 2 pi / Lb */
    double inv_mass;         /* 1 / Ms */
    double dt_m;             /* dt / Ms */
    double f_offset;         /* offset force when on, else 0 */
    double y_lo, y_hi;       /* nut positions with the table at 0 and stroke_m (lead error) */
    double stop_p[2];        /* screw positions there: y_lo - half_play, y_hi + half_play */
    double stop_c[2];        /* eq. 9's C1 (Lt - p) + C2 at those */
    double x_lo, x_hi;       /* end-stop limits of s.x_m for the current frame's force
                                (+-inf when endstops are off) */
    double half_play;        /* backlash_m / 2 when backlash is on, else 0 */
    double comp_c1, comp_c2; /* C1, C2 when compliance is on, else 0 */
    double cog_k;            /* cogging: 2 pi cogging_per_rev / Lb [rad/m] */
    double lead_k;           /* lead error: 2 pi / lead_error_period_m [rad/m] */
    double motor_res_m;      /* Lb / motor_counts_per_rev */
    double delay_frames; /* scale delay in frames, for the substep count in delay_substeps */
    int32_t delay_substeps;
    int32_t delay_clamped;
    struct plant_dir dir[2];
};

/* What one frame produces: the state message's fields and the encoder outputs. */
struct plant_out {
    double t_s;           /* simulated time at the end of the frame */
    double x_table_m;     /* table position (what the linear scale sees, undelayed) */
    double x_motor_m;     /* motor position, table-equivalent theta * Lb / (2 pi) */
    double v_mps;         /* rigid-body velocity of eq. 1 */
    double a_mps2;        /* acceleration of eq. 1 (0 while stuck) */
    double f_drive_n;     /* u of eq. 2 (0 when the drive is disabled) */
    double f_friction_n;  /* Ff of eq. 3, or the static friction while stuck */
    double defl_m;        /* delta_t of eq. 9; x_table = x_motor - defl_m (without backlash
                             and lead error) */
    double x_motor_enc_m; /* motor-encoder reading: counts * Lb / counts_per_rev, or the
                             exact motor position when quantisation is off */
    double x_scale_m;     /* linear-scale reading (delayed when feedback_delay is on):
                             counts * scale_res, or exact when quantisation is off */
    int64_t motor_counts; /* floor(x_motor / (Lb / counts_per_rev)) */
    int64_t scale_counts; /* floor(x_scale / scale_res) */
    int32_t flags;        /* PLANT_FLAG_* */
};

/* Largest q = dt max|dFf/dv| / (2 Ms) plant_init accepts (paper values at 80 kHz:
 * 2.3e-3). Beyond it the O(q^2) terms the scheme drops stop being small. */
#define PLANT_Q_MAX 0.05

/* Checks p (plant_params_check) and dt_s (finite, > 0, and small enough for the
 * integrator: q <= PLANT_Q_MAX, see docs/model.md), precomputes the constants, and
 * puts the axis at rest (stuck) at x0_m. Returns 0 or -EINVAL. */
int plant_init(struct plant *pl, const struct plant_params *p, double dt_s, struct hb_err *e);

/* Puts the axis back at rest at x0_m, as plant_init did. */
void plant_reset(struct plant *pl);

/* One substep of dt_s with command voltage u_v (eq. 2; enable = false gives u = 0).
 * Does not sample the feedback-delay line (plant_frame does). */
void plant_step(struct plant *pl, double u_v, bool enable);

/* substeps substeps with a constant command (the ADC sample of the frame), then the
 * deflection, backlash, lead-error and encoder models; fills out. With substeps <= 0
 * time does not advance: out holds the current state under this command (its wind-up
 * included) and the delay line is not sampled. */
void plant_frame(struct plant *pl, double u_v, bool enable, int substeps,
                 struct plant_out *out);

/* The end-stop event of a frame whose flags went from last_flags to flags: -1 when
 * the table neither reached nor left an end stop, else 1 (reached; text names which)
 * or 0 (left), with the event's text in text. One text for plantd and the in-process
 * loop, so their logs say the same. */
int plant_end_stop_event(int32_t last_flags, int32_t flags, char *text, size_t len);

/* Sets the rigid-body state of eq. 1 to motor position x_motor_m (table-equivalent)
 * moving at v_mps, consistently: direction and Stribeck term for v != 0, stuck (static
 * friction holds until the applied force exceeds break-away) for v == 0; not at an end
 * stop. The backlash play, the delay line and the step and frame counters are kept.
 * For re-initialising a simulation at a measured state (hil doctor's windows); the
 * next plant_frame() continues from it exactly as from a state the plant reached
 * itself. */
void plant_set_motion(struct plant *pl, double x_motor_m, double v_mps);

/* A frame of the transmission alone: the motor is *given* (at x_motor_m moving at v_mps
 * at the end of the frame, e.g. a measured encoder trajectory) instead of integrated
 * from eq. 1; the frame's force u_v then winds coupling and screw (eq. 9), the play,
 * the lead error, the delay line and the encoders follow as in plant_frame(), and out
 * is filled the same way (a_mps2 and f_friction_n for the given state). Given the
 * motor positions plant_frame() produced, the table outputs are the same to rounding
 * (the play at a reversal inside a frame: see model.c). End stops are not modelled
 * here. substeps sets the frame period (for the delay line and t_s) as in
 * plant_frame(). */
void plant_frame_follow(struct plant *pl, double x_motor_m, double v_mps, double u_v,
                        bool enable, int substeps, struct plant_out *out);

/* Eq. 3, sliding friction at velocity v with p's switches (v >= 0 takes the positive
 * branch, as printed). Not the static friction of a sticking axis. */
double plant_friction_n(const struct plant_params *p, double v_mps);

/* The bracket of eq. 9, C1 (Lt - x) + C2 [m/N], at table position x; 0 when compliance
 * is off. */
double plant_compliance_m_per_n(const struct plant_params *p, double x_m);

/* Signed break-away force in direction dir (+1 or -1): |Fs| with stribeck on, |Fc| with
 * it off, 0 with both off (coulomb off, stribeck on: |Fs - Fc|). */
double plant_breakaway_n(const struct plant_params *p, int dir);

/* Largest scale_delay_s the delay line holds at a frame period of frame_s. */
double plant_delay_max_s(double frame_s);

#endif
