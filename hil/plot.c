#include "hil/plot.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "hil/outdir.h"

int plot_gnuplot(const char *dir, const char *script, struct hil_err *e)
{
    int fd[2];
    if (pipe(fd) < 0)
        return hil_err_set(e, -errno, "pipe: %s", strerror(errno));
    pid_t p = fork();
    if (p == 0) {
        dup2(fd[0], 0);
        close(fd[0]);
        close(fd[1]);
        if (chdir(dir) < 0)
            _exit(126);
        execlp("gnuplot", "gnuplot", (char *)NULL);
        _exit(127);
    }
    close(fd[0]);
    size_t n = strlen(script);
    ssize_t w = write(fd[1], script, n);
    close(fd[1]);
    int st = 0;
    waitpid(p, &st, 0);
    if (w != (ssize_t)n || !WIFEXITED(st) || WEXITSTATUS(st)) {
        int code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
        if (code == 127)
            return hil_err_set(e, -ENOENT, "gnuplot not found (Debian package gnuplot-nox)");
        return hil_err_set(e, -EIO, "gnuplot failed (exit %d) in %s", code, dir);
    }
    return 0;
}

/* pngcairo when the build has it, png (libgd) otherwise. */
#define TERM                                                                                   \
    "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) { set terminal pngcairo size 1000,500 } "   \
    "else { set terminal png size 1000,500 }\n"

int plot_run(const struct runlog *l, const char *dir, struct hil_err *e)
{
    FILE *f = outdir_fopen(dir, "plot.dat", e);
    if (!f)
        return -EIO;
    size_t ns = l->n[HIL_MSG_STATE], nc = l->n[HIL_MSG_CTRL];
    if (ns < 2) {
        fclose(f);
        return hil_err_set(e, -ENODATA, "%s: too few states in the log to plot", dir);
    }
    const hil_state_t *s = runlog_state(l);
    const hil_ctrl_t *c = runlog_ctrl(l);
    double frame_s = l->have_bench ? 1.0 / l->bench.frame_hz : 1e-4;
    size_t step = ns > 20000 ? ns / 20000 : 1;
    fprintf(f, "# t_s x_ref_mm x_table_mm x_motor_mm fe_um u_V\n");
    size_t j = 0;
    for (size_t i = 0; i < ns; i += step) {
        while (j < nc && c[j].tick < s[i].tick)
            j++;
        bool hc = j < nc && c[j].tick == s[i].tick;
        fprintf(f, "%.6f %.6f %.6f %.6f %.4f %.5f\n", (s[i].tick + 1) * frame_s,
                hc ? c[j].x_ref_m * 1e3 : NAN, s[i].x_table_m * 1e3, s[i].x_motor_m * 1e3,
                hc ? c[j].fe_m * 1e6 : NAN, hc ? c[j].u_v : NAN);
    }
    if (outdir_fclose(f, dir, "plot.dat", e) < 0)
        return -EIO;
    static const char script[] =
        TERM "set datafile missing 'nan'\nset grid\nset key top right\nset xlabel 'time (s)'\n"
        "set output 'position.png'\nset ylabel 'position (mm)'\nset title 'Position'\n"
        "plot 'plot.dat' u 1:2 w l lw 2 t 'reference', '' u 1:3 w l t 'table (linear scale)',"
        " '' u 1:4 w l dt 2 t 'motor (encoder)'\n"
        "set output 'following_error.png'\nset ylabel 'following error (um)'\n"
        "set title 'Following error (controller)'\nplot 'plot.dat' u 1:5 w l t 'following error'\n"
        "set output 'command.png'\nset ylabel 'command (V)'\nset title 'Command voltage'\n"
        "plot 'plot.dat' u 1:6 w l t 'DAC command'\n";
    return plot_gnuplot(dir, script, e);
}
