/* doctor: the discrepancy workflow (`hil doctor`; docs/doctor.md).
 *
 * Given measured data from an axis (command voltage, motor encoder, linear scale) and
 * a base model that is known to be incomplete, find where model and measurement
 * disagree, name the physical effect that is missing (a vocabulary of eleven, each a
 * named, parameterised part of the plant library's model), fit it, add it, and repeat
 * until nothing significant is left. docs/doctor.md describes the method and its
 * evaluation; in short:
 *
 * - The model is the plant library itself (plant/plant.h). Its motor dynamics (eq. 1
 *   with friction, mass, cogging, offset force) and its transmission (eq. 9 compliance,
 *   backlash, lead error, scale delay) are replayed separately, which the plant's
 *   structure makes exact: the motor channel does not depend on the transmission.
 *   The motor channel is an output-error replay of the measured command in windows
 *   (default 0.1 s) re-initialised at the measured motor position and velocity; the
 *   initial-state error of each window (position offset, and the initial velocity
 *   through its sensitivity from the variational equation) is projected out. The table
 *   channel replays the transmission driven by the measured motor trajectory and the
 *   command (plant_frame_follow), continuously, with one constant scale offset.
 * - The gap is the RMS of both channels' output errors with the measurement noise
 *   (estimated from the data alone) subtracted: the systematic disagreement, in um.
 * - Each step screens every candidate (an effect switched on, or an effect already on
 *   refit), fitted with the effects it is refit with (GSL nonlinear least squares),
 *   confirms the best of every channel and accepts one only when the evidence is strong
 *   on scale-free tests that hold when the model error dwarfs the noise: the share of
 *   its channel's output error it removes (Winsorised over windows, on held-out halves),
 *   a bounded test over windows, the force balance of eq. 1 in steady sliding for motor
 *   effects, split-half agreement, a clear win over its look-alike, and a BIC floor.
 *   What no candidate explains is reported as unexplained.
 *
 * Lifecycle: fill a struct doctor_data (doctor_data_load_csv, or doctor_data_set from
 * arrays), a base struct plant_params, and struct doctor_opts (doctor_opts_default);
 * doctor_run() fills a struct doctor_result (it allocates; doctor_result_free releases);
 * doctor_write_json() writes doctor.json. The library prints nothing; the analysis
 * uses opts.threads threads internally (each replay splits its windows among them; the
 * result does not depend on the count). doctor_run turns GSL's abort-on-error handler
 * off (gsl_set_error_handler_off, process-wide): GSL's errors come back as return
 * codes. Several doctor_runs may run in parallel threads.
 *
 *     struct doctor_data d;
 *     if (doctor_data_load_csv(&d, "measured.csv", &e) < 0) die(e.msg);
 *     struct doctor_opts o;
 *     doctor_opts_default(&o);
 *     struct doctor_result r;
 *     if (doctor_run(&d, &base, &o, &r, &e) < 0) die(e.msg);
 *     doctor_write_json(&r, "measured.csv", "base.ini", stdout);
 *     doctor_result_free(&r), doctor_data_free(&d);
 */
#ifndef HIL_DOCTOR_DOCTOR_H
#define HIL_DOCTOR_DOCTOR_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "common/err.h"
#include "plant/plant.h"

/* The vocabulary of doctor.json (docs/doctor.md section 5), in this order. */
enum doctor_effect {
    DOCTOR_VISCOUS,
    DOCTOR_COULOMB,
    DOCTOR_STRIBECK,
    DOCTOR_FRICTION_ASYMMETRY,
    DOCTOR_MASS,
    DOCTOR_COMPLIANCE,
    DOCTOR_BACKLASH,
    DOCTOR_FEEDBACK_DELAY,
    DOCTOR_COGGING,
    DOCTOR_LEAD_ERROR,
    DOCTOR_OFFSET_FORCE,
    DOCTOR_N_EFFECTS
};

/* "viscous", ..., or "?" for an out-of-range value. */
const char *doctor_effect_name(int effect);

/* The effect with that name, or -1. */
int doctor_effect_parse(const char *name);

/* Which replayed channel an effect changes: the motor dynamics (eq. 1) or the
 * transmission to the table (eq. 9 and the kinematic effects). */
enum doctor_channel { DOCTOR_CH_MOTOR = 0, DOCTOR_CH_TABLE = 1 };
enum doctor_channel doctor_effect_channel(int effect);

/* ---------------------------------------------------------------------------------- */
/* Data                                                                               */
/* ---------------------------------------------------------------------------------- */

/* Uniformly sampled measured data, SI units. Sample k: u_v[k] is the command the drive
 * receives over [t_k, t_k + dt_s); x_motor_m[k] (motor encoder, table-equivalent) and
 * x_table_m[k] (linear scale) are read at t_k (the convention of hil replay's CSV
 * mode). x_ref_m may be NULL. line[k] is the CSV line (or log tick) of sample k, for
 * messages.
 *
 * A record with one sensor (has_table false: no x_table_m column, an empty one, or one
 * equal to x_motor_m on every row) has only the motor channel: x_table_m then holds a
 * copy of x_motor_m that nothing reads, and the table-side effects are not tested. */
struct doctor_data {
    size_t n;
    double dt_s;        /* the record's grid: a least-squares fit over all timestamps */
    double t0_s;
    double jitter_max;  /* largest timestamp deviation from the grid, in sample periods */
    bool has_table;     /* false: one sensor */
    char one_sensor[96]; /* why, when !has_table */
    double *u_v, *x_motor_m, *x_table_m, *x_ref_m;
    long *line;
    char source[256];
};

/* Loads the CSV of docs/doctor.md section 1: header t_s,u_V,x_motor_m[,x_table_m]
 * (x_ref_m optional, other columns ignored; x_table_m missing, empty on every row or
 * equal to x_motor_m: one sensor). Timestamps may jitter about a uniform grid (common/
 * csv.h, csv_grid). Returns 0, -ENOENT, -EINVAL (bad row, missing column, a gap, a
 * reversal or drift of the timestamps, a value that is not finite or not plausible,
 * fewer than 1000 samples: the message names file:line and column), -ENOMEM. */
int doctor_data_load_csv(struct doctor_data *d, const char *path, struct hb_err *e);

/* The same from a table already read (common/csv.h: columns by name; a halsampler
 * recording read with common/halsampler.h gives one). */
struct csv;
int doctor_data_from_table(struct doctor_data *d, const struct csv *t, struct hb_err *e);

/* Copies n samples from arrays (x_table_m may be NULL: one sensor; x_ref may be NULL;
 * line may be NULL: 0..n-1). Checks as doctor_data_load_csv does. Returns 0, -EINVAL,
 * -ENOMEM. */
int doctor_data_set(struct doctor_data *d, size_t n, double dt_s, const double *u_v,
                    const double *x_motor_m, const double *x_table_m, const double *x_ref_m,
                    const long *line, const char *source, struct hb_err *e);

void doctor_data_free(struct doctor_data *d);

/* ---------------------------------------------------------------------------------- */
/* Options                                                                            */
/* ---------------------------------------------------------------------------------- */

struct doctor_opts {
    double plant_hz; /* integration rate of the replay: the record's rate times the
                        whole number of substeps nearest to it (at least one); 0 (the
                        default): 8 substeps per sample within 20 .. 80 kHz */
    double window_s; /* length of the re-initialised motor windows (0.1 s) */
    int max_steps;   /* steps (effects added or refit) at most (4) */
    int threads;     /* threads for the motor windows (2) */
    /* Evidence thresholds (docs/doctor.md, "Evidence"): */
    double min_dbic;      /* BIC improvement (10: "very strong", Kass & Raftery): that the
                             change is more than noise */
    double min_share;     /* share of its channel's output error (chi^2, noise included)
                             the candidate removes, on all windows and on each held-out
                             half (0.1): that it is a material part of what is wrong, when
                             the model error dwarfs the noise and the BIC decides nothing */
    double min_eq_share;  /* a motor-channel candidate must also remove this share of the
                             equation error of eq. 1 over the sliding blocks (0.1): the
                             steady force balance, which dynamics the vocabulary lacks
                             (pre-sliding, frictional lag) do not enter, must agree */
    double min_z;         /* z of the bounded per-window improvement over all windows (4) */
    double min_z_holdout; /* the same z on the held-out half, each half (2.8: the full
                             set's 4 for half as many windows, 4 / sqrt 2) */
    double max_split;     /* the two halves' fits disagree by at most this share of the
                             candidate's own change of the replay (0.3) */
    double lookalike_margin; /* share margin over the look-alike (0.05); docs/doctor.md
                                section 6 has the whole look-alike rule */
};

void doctor_opts_default(struct doctor_opts *o);

/* ---------------------------------------------------------------------------------- */
/* Result                                                                             */
/* ---------------------------------------------------------------------------------- */

#define DOCTOR_MAX_STEPS 6
#define DOCTOR_MAX_PARAMS 12

/* One fitted parameter, a key of plant/plant.h's params (or "cogging_per_rev"). */
struct doctor_param {
    char key[40];
    double value;  /* fitted */
    double se;     /* standard error from the fit's Jacobian (0 for a chosen integer) */
    double before; /* its value in the model before the step */
};

/* The evidence for one candidate against the model without it (the null). Window
 * statistics use d_w = (chi2_null,w - chi2_w) / (chi2_null,w + chi2_w), bounded in
 * [-1, 1] both ways, so that a few windows where the fit does very well or very badly
 * (a reversal, a spike) cannot swing the test. */
struct doctor_evidence {
    double dchi2;          /* chi^2 (noise-normalised) of the model before minus after */
    double dbic;           /* dchi2 - k ln N */
    int k;                 /* parameters added or refit for the effect */
    double n_samples;      /* residual samples of the channel */
    double share;          /* dchi2 / chi2 of the null: the share of the channel's output
                              error the candidate removes (all windows) */
    double share_holdout[2]; /* the same, fit on half A of the windows tested on half B,
                                and vice versa (halves: a fixed random assignment) */
    double eq_share;       /* motor effects: the share of the equation error of eq. 1
                              (force residual over the sliding blocks, squared) the
                              candidate removes; NaN for table effects */
    double z_windows;      /* mean / standard error of d_w over all windows */
    double frac_better;    /* fraction of windows that improve */
    double z_holdout[2];   /* z of d_w on the held-out windows: fit on half A, tested on
                              half B; and vice versa */
    double split;          /* RMS difference of the two halves' replays over RMS of the
                              candidate's own change of the replay */
    int lookalike;         /* its look-alike (-1: none screened) */
    double lookalike_share; /* that one's held-out share in the screening */
    bool accepted;
    char verdict[400]; /* why accepted or rejected */
};

/* Gap of a model: the RMS output error with the measurement noise subtracted. */
struct doctor_gap {
    double total_um;                   /* both channels pooled: the gap */
    double motor_um;                   /* motor channel alone */
    double table_um;                   /* table channel alone */
    double rms_motor_um, rms_table_um; /* raw RMS output errors, noise included */
};

/* How strongly a residual depends on one variable: the correlation ratio eta^2 (the
 * share of the residual's variance its binned means explain), 0..1. */
#define DOCTOR_N_VARS 12
enum doctor_var {
    DOCTOR_VAR_F_VELOCITY,     /* motor force residual vs velocity */
    DOCTOR_VAR_F_ACCEL,        /* ... vs acceleration */
    DOCTOR_VAR_F_DIRECTION,    /* ... vs direction of motion */
    DOCTOR_VAR_F_POSITION,     /* ... vs position */
    DOCTOR_VAR_F_ANGLE,        /* ... vs motor angle (one revolution) */
    DOCTOR_VAR_T_VELOCITY,     /* table output error vs velocity */
    DOCTOR_VAR_T_FORCE,        /* ... vs drive force (the input) */
    DOCTOR_VAR_T_DIRECTION,    /* ... vs direction */
    DOCTOR_VAR_T_POSITION,     /* ... vs position */
    DOCTOR_VAR_T_POS_MOD_LEAD, /* ... vs position modulo the lead */
    DOCTOR_VAR_T_REVERSAL,     /* ... vs motor travel since the last reversal */
    DOCTOR_VAR_T_ANGLE,        /* ... vs motor angle */
};
const char *doctor_var_name(int var);

struct doctor_analysis {
    double eta2[DOCTOR_N_VARS];
    double xcorr_u, xcorr_u_lag_ms; /* peak normalised cross-correlation of the table
                                       error with the drive force, and its lag */
    double xcorr_v, xcorr_v_lag_ms; /* ... with the velocity */
    double force_rms_n;             /* RMS of the motor force residual */
};

/* Residuals of one model, per sample, for the plots: NaN where not covered. */
struct doctor_trace {
    double *r_motor_m; /* motor output error (window replay, initial state projected out) */
    double *r_table_m; /* table output error (transmission replay, offset removed) */
    double *f_res_n;   /* force residual of eq. 1 per sample (block value), NaN outside
                          sliding blocks */
};

struct doctor_step {
    int effect;  /* enum doctor_effect */
    bool refit;  /* the effect was already in the model: its parameters corrected
                    ("action": "refit"); else added ("add") */
    int nparams; /* the effect's own parameters */
    struct doctor_param params[DOCTOR_MAX_PARAMS];
    int nrefit; /* parameters of other effects refit jointly */
    struct doctor_param refit_params[DOCTOR_MAX_PARAMS];
    struct doctor_evidence ev;
    struct doctor_gap gap_after;
    int signature;      /* enum doctor_var that gives the effect away */
    double eta2_before; /* of that variable, before and after the step */
    double eta2_after;
};

/* One candidate of a step's screening: every effect of the vocabulary that applies
 * (the table's need a linear scale), fitted alone on half A of the windows and scored
 * on half B; the best are then confirmed (refit jointly, the halves swapped) and
 * tested. */
struct doctor_candidate {
    int effect;
    bool refit;
    double dbic;          /* screening: all windows */
    double share_holdout; /* screening: its share of the channel's output error on half
                             B (held out) */
    double z_holdout;     /* screening: z of d_w on half B */
    double eq_share;      /* screening: its share of the equation error (motor effects) */
    bool confirmed;       /* refit jointly and tested: ev holds the evidence */
    struct doctor_evidence ev;
    /* A confirmed candidate that passed every test of the evidence is replayed on the
     * whole record before it becomes the step: a step must shrink the gap (the windowed
     * scores are Winsorised; the gap is not, and a few windows thrown far off can grow
     * it). gap_grew: it did not, and was rejected; the gaps (um) before and with it, NaN
     * where it was not tried. */
    double gap_before_um, gap_after_um;
    bool gap_grew;
    char verdict[400];    /* why it was accepted, rejected or not confirmed */
    int nparams;          /* the screening fit's parameters (half A) */
    struct doctor_param params[DOCTOR_MAX_PARAMS];
    int nparams_b;        /* a confirmed candidate's fit on half B */
    struct doctor_param params_b[DOCTOR_MAX_PARAMS];
};

/* A disagreement that no effect of the vocabulary explains, per channel, after the
 * last step. */
struct doctor_unexplained {
    bool present;        /* the channel's remaining gap is resolved: above twice the
                            channel's floor, sqrt(0.02) times its noise */
    double gap_um;       /* the channel's remaining systematic gap */
    double share_of_base; /* its square against the base model's (0..1) */
    int var[3];          /* where: the variables its residual depends on most */
    double eta2[3];
    double t_from_s[3], t_to_s[3], rms_um[3]; /* the windows with the largest residual */
    int best_effect;     /* the best candidate of the channel in the last screening, -1 */
    double best_share;   /* its held-out share */
};

/* Whether the command is constant over a sample, as the record's convention says (docs/
 * doctor.md section 1). A controller faster than the record changes it within a sample;
 * then part of a change that row k+1 records acts before t_k+1, which the positions
 * show, and no replay of the rows can be exact. The rule is empirical (doctor/data.c,
 * alias_check, has its calibration). */
struct doctor_aliasing {
    bool detected; /* decided, and lead >= 0.15 */
    bool decided;  /* the record resolves the lead: se <= 0.05 */
    double lead;   /* the fraction of a command change that acts before its row (about 0
                      where the convention holds; NaN: too few spans to tell) */
    double se;     /* its standard error */
    size_t spans;  /* spans of steady sliding the test used (doctor/data.c) */
};

struct doctor_result {
    struct plant_params base, model; /* model: base with the accepted effects */
    struct doctor_aliasing aliasing;
    struct doctor_gap gap_before, gap_after;
    double noise_motor_um, noise_table_um; /* measurement noise (RMS) from the data */
    /* The smallest gap the noise subtraction resolves: the noise variance is known to
     * about 2 % (the quantisation error is uniform only on average), so a gap below
     * sqrt(0.02) times the pooled noise is indistinguishable from none. Gap ratios
     * divide by max(gap_after, gap_floor_um). */
    double gap_floor_um;
    double plant_hz, window_s;
    size_t n_windows, n_motor, n_table; /* windows; residual samples per channel */
    /* Windows in which the measured motor moves (faster than 1 mm/s somewhere in it):
     * only those can tell one model from another (a window at rest stays at rest under
     * every candidate). A record with none is refused (doctor_run: -EINVAL, "does not
     * excite the model"). With fewer than min_windows_moving, ceil(min_z^2) (16: the
     * window z of a change that shows in m windows and nowhere else is about sqrt(m)),
     * no effect can pass the window tests, so finding none says nothing either. */
    size_t n_windows_moving, min_windows_moving;
    int nsteps;
    struct doctor_step steps[DOCTOR_MAX_STEPS];
    /* The screening of every step: screen[i] led to steps[i]; screen[nsteps] is the
     * one that found nothing more (when the step limit did not end the run first). */
    int nscreens;
    int ncand[DOCTOR_MAX_STEPS + 1];
    struct doctor_candidate cand[DOCTOR_MAX_STEPS + 1][DOCTOR_N_EFFECTS];
    char stop_reason[200];
    struct doctor_unexplained unexplained[2]; /* enum doctor_channel */
    bool one_sensor; /* no linear scale: the table channel and its effects are skipped */
    char one_sensor_why[96];
    double dt_s, jitter_max; /* the record's grid and its timestamps' largest deviation
                                from it, in sample periods */
    struct doctor_analysis analysis_before, analysis_after;
    /* Signals for the plots, per sample (n = data n): the motor's velocity and
     * acceleration (local fits), drive force, motor angle (rad, one revolution),
     * position modulo the lead, signed travel since the last reversal, position.
     * traces[0]: the base model, traces[i]: after step i. */
    size_t n;
    double *t_s, *v_mps, *a_mps2, *f_drive_n, *angle_rad, *pos_mod_lead_m, *travel_m, *x_m;
    struct doctor_trace traces[DOCTOR_MAX_STEPS + 1];
    double runtime_s; /* wall-clock time of doctor_run */
    double cpu_s;     /* CPU time of the process meanwhile (all its threads) */
    int evaluations;  /* model replays run */
};

/* Runs the workflow. base is the model to start from (its quantisation and end stops
 * are ignored in the replay: the replay compares exact model positions with the
 * measured readings, and the data must not touch the end stops). Returns 0, -EINVAL
 * (options, base params that plant_init rejects, data without motion: no window in
 * which the motor moves, "does not excite the model"), -ERANGE (the replay of the
 * base model is not finite: the message names the record's line and the quantity),
 * -ENOMEM. */
int doctor_run(const struct doctor_data *d, const struct plant_params *base,
               const struct doctor_opts *o, struct doctor_result *r, struct hb_err *e);

/* Writes doctor.json (docs/doctor.md documents every key) with jansson. input and
 * params_path are recorded as given. Returns 0, -ENOMEM or -EIO. */
int doctor_write_json(const struct doctor_result *r, const char *input, const char *params_path,
                      FILE *f);

void doctor_result_free(struct doctor_result *r);

#endif
