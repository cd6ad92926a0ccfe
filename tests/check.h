/* check: the smallest test harness that prints what `make test` collects.
 *
 * Each case prints "ok - NAME" or "not ok - NAME" followed by the failed
 * assertions; check_done() prints "N passed, N failed" and returns the exit code.
 *
 *     CHECK_CASE("ring wraps") {
 *         CHECK(n == 4, "n = %d", n);
 *     }
 *     return check_done();
 *
 * CHECK records a failure with file:line and a printf-style explanation and goes on.
 * A case proves something only by its assertions: one that ran none is reported
 * "not ok - NAME" with "no assertion", so a case whose set-up bailed out before its
 * first CHECK fails instead of passing. CHECK_FAIL records a set-up that failed (a
 * file that would not load, a helper that could not run) as a failed assertion; one
 * outside any case fails the run too.
 * Header-only; one test executable includes it once.
 */
#ifndef HIL_TESTS_CHECK_H
#define HIL_TESTS_CHECK_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int check_passed_, check_failed_, check_case_failed_, check_asserts_;
static char check_case_name_[200];
static char check_log_[8192];

static void check_case_end_(void)
{
    if (!check_case_name_[0])
        return;
    if (!check_case_failed_ && check_asserts_ == 0)
        snprintf(check_log_, sizeof check_log_, "    no assertion: the case checked nothing\n");
    if (check_case_failed_ || check_asserts_ == 0) {
        printf("not ok - %s\n%s", check_case_name_, check_log_);
        check_failed_++;
    } else {
        printf("ok - %s\n", check_case_name_);
        check_passed_++;
    }
    fflush(stdout);
    check_case_name_[0] = 0;
    check_log_[0] = 0;
}

static void check_case_begin_(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void check_case_begin_(const char *fmt, ...)
{
    check_case_end_();
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(check_case_name_, sizeof check_case_name_, fmt, ap);
    va_end(ap);
    check_case_failed_ = 0;
    check_asserts_ = 0;
}

static void check_fail_(const char *file, int line, const char *expr, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static void check_fail_(const char *file, int line, const char *expr, const char *fmt, ...)
{
    char why[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    if (!check_case_name_[0]) /* reported by the next case's start or check_done */
        snprintf(check_case_name_, sizeof check_case_name_, "(outside any case)");
    size_t n = strlen(check_log_);
    snprintf(check_log_ + n, sizeof check_log_ - n, "    %s:%d: %s: %s\n", file, line, expr, why);
    check_case_failed_ = 1;
    check_asserts_++;
}

/* Runs the block once as a named case. */
#define CHECK_CASE(...) for (int check_once_ = (check_case_begin_(__VA_ARGS__), 1); check_once_; check_once_ = 0)

#define CHECK(cond, ...)                                                                       \
    do {                                                                                       \
        check_asserts_++;                                                                      \
        if (!(cond))                                                                           \
            check_fail_(__FILE__, __LINE__, #cond, __VA_ARGS__);                               \
    } while (0)

/* A set-up that failed: a failed assertion with the reason. */
#define CHECK_FAIL(...) check_fail_(__FILE__, __LINE__, "set-up", __VA_ARGS__)

/* |a - b| <= tol, printing both and the difference. */
#define CHECK_NEAR(a, b, tol)                                                                  \
    do {                                                                                       \
        double check_a_ = (a), check_b_ = (b), check_t_ = (tol);                               \
        check_asserts_++;                                                                      \
        if (!(fabs(check_a_ - check_b_) <= check_t_))                                          \
            check_fail_(__FILE__, __LINE__, #a " ~ " #b, "%.9g vs %.9g, diff %.3g > tol %.3g", \
                        check_a_, check_b_, fabs(check_a_ - check_b_), check_t_);              \
    } while (0)

static int check_done(void)
{
    check_case_end_();
    printf("%d passed, %d failed\n", check_passed_, check_failed_);
    return check_failed_ ? 1 : 0;
}

#endif
