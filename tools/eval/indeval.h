/* indeval: hil doctor's evaluation on records of the independent simulator
 * (tools/eval/indsim.h), the second matrix of make doctor-eval.
 *
 * The simulator shares the paper's parameters with the plant library but none of its
 * code: LuGre, tanh or Karnopp friction instead of exact stick events, an adaptive
 * Runge-Kutta integrator instead of the fixed second-order one, a PID or P-PI controller
 * instead of ctrld's. So every base model leaves a disagreement of its own, which the
 * vocabulary cannot explain, and the doctor must name the hidden effect anyway, and
 * nothing on clean records.
 *
 * Variations: the friction law and controller and profile of the records, the rate and
 * the sensors. Per variation and seed a clean record (the truth is params/paper.ini)
 * gives the reference gap; each case hides one effect (at params/paper.ini [effects]
 * magnitudes, or by a base without a term of the truth), or gives a base wrong in one
 * parameter (a refit), or both. The EMPS stand-in (indsim --preset emps) is scored as
 * the real record is judged: viscous, coulomb and offset_force named, viscous and
 * coulomb within 10 %, the final gap no larger than the true model's.
 *
 *     struct indeval_opts o = {.work = "build/doctor-eval", .seeds = 2};
 *     indeval_run(&o, stdout);          progress lines
 *     indeval_report(&o, report);       the markdown section
 *     indeval_free(&o);
 */
#ifndef HIL_TOOLS_EVAL_INDEVAL_H
#define HIL_TOOLS_EVAL_INDEVAL_H

#include <stdbool.h>
#include <stdio.h>

struct indeval_result; /* the cases' outcomes, internal */

struct indeval_opts {
    const char *work; /* scratch directory for the records */
    int seeds;        /* seeds per variation (1 .. 10) */
    double duration_s; /* record length (30) */
    bool quick;       /* one variation only: for a smoke run */
    /* results */
    struct indeval_result *res;
    int nres;
    double wall_s;
};

/* Runs the matrix, printing one line per case to progress. Returns 0 or -ENOMEM. */
int indeval_run(struct indeval_opts *o, FILE *progress);

/* Writes the results (targets, confusion matrices, cases, run times) as markdown. */
void indeval_report(const struct indeval_opts *o, FILE *f);

void indeval_free(struct indeval_opts *o);

#endif
