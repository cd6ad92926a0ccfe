/* doctor: the discrepancy workflow of DESIGN.md section 9 (`hil doctor`).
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
 *   refit), refits the best ones jointly with the parameters the candidate is
 *   confounded with (GSL nonlinear least squares), and accepts one only when the
 *   evidence is strong: BIC, a paired test over windows, split-half stability and
 *   held-out improvement, and a clear win over its look-alike.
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
 *     doctor_write_json(&r, stdout);
 *     doctor_result_free(&r), doctor_data_free(&d);
 */
#ifndef HIL_DOCTOR_DOCTOR_H
#define HIL_DOCTOR_DOCTOR_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "common/err.h"
#include "plant/plant.h"

/* The vocabulary of doctor.json (DESIGN.md section 9), in this order. */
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
 * messages. */
struct doctor_data {
    size_t n;
    double dt_s;
    double t0_s;
    double *u_v, *x_motor_m, *x_table_m, *x_ref_m;
    long *line;
    char source[256];
};

/* Loads the CSV of DESIGN.md section 6: header t_s,u_V,x_motor_m,x_table_m (x_ref_m
 * optional, other columns ignored). Returns 0, -ENOENT, -EINVAL (bad row, missing
 * column, non-uniform sampling, a value that is not finite, fewer than 1000 samples:
 * the message names file:line and column), -ENOMEM. */
int doctor_data_load_csv(struct doctor_data *d, const char *path, struct hil_err *e);

/* Copies n samples from arrays (x_ref may be NULL, line may be NULL: 0..n-1). Checks
 * as doctor_data_load_csv does. Returns 0, -EINVAL, -ENOMEM. */
int doctor_data_set(struct doctor_data *d, size_t n, double dt_s, const double *u_v,
                    const double *x_motor_m, const double *x_table_m, const double *x_ref_m,
                    const long *line, const char *source, struct hil_err *e);

void doctor_data_free(struct doctor_data *d);

/* ---------------------------------------------------------------------------------- */
/* Options                                                                            */
/* ---------------------------------------------------------------------------------- */

struct doctor_opts {
    double plant_hz; /* integration rate of the replay (80000); plant_hz * dt_s must be
                        a whole number */
    double window_s; /* length of the re-initialised motor windows (0.1 s) */
    int max_steps;   /* effects added at most (4) */
    int threads;     /* threads for the motor windows (2) */
    /* Evidence thresholds (docs/doctor.md, "Evidence"): */
    double min_dbic;         /* BIC improvement (10: "very strong", Kass & Raftery) */
    double min_z;            /* paired z over windows of the improvement (4) */
    double min_z_holdout;    /* the same z on the held-out half, each half (2.8: the
                                full set's 4 for half as many windows, 4 / sqrt 2) */
    double max_split;        /* |theta_even - theta_odd| / |theta - theta_null| (0.3) */
    double lookalike_margin; /* BIC margin over the look-alike (10) */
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

struct doctor_evidence {
    double dchi2;          /* chi^2 (noise-normalised) of the model before minus after */
    double dbic;           /* dchi2 - k ln N */
    int k;                 /* parameters added or refit for the effect */
    double n_samples;      /* residual samples of the channel(s) */
    double z_windows;      /* mean / standard error of the per-window improvement */
    double frac_better;    /* fraction of windows that improve */
    double z_holdout[2];   /* fit on even windows, tested on odd ones; and vice versa */
    double split;          /* |theta_even - theta_odd| / |theta - theta_null| */
    int lookalike;         /* its look-alike (-1: none screened) */
    double lookalike_dbic; /* that one's dbic */
    bool accepted;
    char verdict[160]; /* why accepted or rejected */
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
    bool refit;  /* the effect was already in the model: its parameters corrected */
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

/* The screening table of a step: every candidate's best fit alone. */
struct doctor_candidate {
    int effect;
    bool refit;
    double dbic;
    bool confirmed; /* refit jointly and tested */
    struct doctor_evidence ev;
};

struct doctor_result {
    struct plant_params base, model; /* model: base with the accepted effects */
    struct doctor_gap gap_before, gap_after;
    double noise_motor_um, noise_table_um; /* measurement noise (RMS) from the data */
    /* The smallest gap the noise subtraction resolves: the noise variance is known to
     * about 2 % (the quantisation error is uniform only on average), so a gap below
     * sqrt(0.02) times the pooled noise is indistinguishable from none. Gap ratios
     * divide by max(gap_after, gap_floor_um). */
    double gap_floor_um;
    double plant_hz, window_s;
    size_t n_windows, n_motor, n_table; /* windows; residual samples per channel */
    int nsteps;
    struct doctor_step steps[DOCTOR_MAX_STEPS];
    /* Screening of the last step (the one that found nothing more, or the limit). */
    int ncand_last;
    struct doctor_candidate cand_last[2 * DOCTOR_N_EFFECTS];
    char stop_reason[200];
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
 * (options, a sample period that is not a whole number of plant steps at plant_hz,
 * base params that plant_init rejects, data without motion), -ENOMEM. */
int doctor_run(const struct doctor_data *d, const struct plant_params *base,
               const struct doctor_opts *o, struct doctor_result *r, struct hil_err *e);

/* Writes doctor.json (docs/doctor.md documents every key). input and params_path are
 * recorded as given. Returns 0 or -EIO. */
int doctor_write_json(const struct doctor_result *r, const char *input, const char *params_path,
                      FILE *f);

void doctor_result_free(struct doctor_result *r);

#endif
