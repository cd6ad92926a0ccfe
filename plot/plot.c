#include "plot/plot.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <sys/wait.h>
#include <unistd.h>

#include "rundir/outdir.h"

int plot_gnuplot(const char *dir, const char *script, struct hb_err *e)
{
    int fd[2];
    if (pipe(fd) < 0)
        return hb_err_set(e, -errno, "pipe: %s", strerror(errno));
    pid_t p = fork();
    if (p == 0) {
        dup2(fd[0], 0);
        close(fd[0]);
        close(fd[1]);
        /* Every script names its outputs. Where gnuplot cannot open one (a full disk) it
         * keeps the output it had, at first its stdout: a PNG must not land on ours. */
        int null = open("/dev/null", O_WRONLY);
        if (null >= 0) {
            dup2(null, 1);
            close(null);
        }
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
            return hb_err_set(e, -ENOENT, "gnuplot not found (Debian package gnuplot-nox)");
        return hb_err_set(e, -EIO, "gnuplot failed (exit %d) in %s", code, dir);
    }
    return 0;
}

/* pngcairo when the build has it, png (libgd) otherwise; text as written. */
#define TERM                                                                                   \
    "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) { set terminal pngcairo size 1000,500 } "   \
    "else { set terminal png size 1000,500 }\nset termoption noenhanced\n"

const char *plot_text(const char *s, char *out, size_t n)
{
    size_t o = 0;
    if (!n)
        return out;
    for (; *s; s++) {
        char c = *s;
        bool esc = strchr("^_@&~{}\\", c) != NULL;
        size_t need = c == '\'' || esc ? 2 : 1;
        if (o + need >= n)
            break;
        if (c == '\'')
            out[o++] = '\'';
        else if (esc)
            out[o++] = '\\';
        out[o++] = c;
    }
    out[o] = 0;
    return out;
}

const char *const plot_run_pngs[PLOT_RUN_NPNG] = {"position.png", "following_error.png",
                                                  "command.png"};

bool plot_png_whole(const char *path)
{
    /* PNG (ISO/IEC 15948): an 8-byte signature, and the file ends with the IEND chunk,
     * whose length, type and CRC are fixed. */
    static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    static const unsigned char iend[12] = {0,   0,   0,    0,    'I',  'E',
                                           'N', 'D', 0xae, 0x42, 0x60, 0x82};
    unsigned char head[8], tail[12];
    int fd = open(path, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0)
        return false;
    struct stat st;
    bool ok = fstat(fd, &st) == 0 && S_ISREG(st.st_mode) &&
              st.st_size >= (off_t)(sizeof sig + sizeof iend) &&
              pread(fd, head, sizeof head, 0) == (ssize_t)sizeof head &&
              pread(fd, tail, sizeof tail, st.st_size - (off_t)sizeof tail) ==
                  (ssize_t)sizeof tail &&
              !memcmp(head, sig, sizeof sig) && !memcmp(tail, iend, sizeof iend);
    close(fd);
    return ok;
}

int plot_run(const struct runlog *l, const char *dir, bool written[PLOT_RUN_NPNG],
             struct hb_err *e)
{
    for (int i = 0; i < PLOT_RUN_NPNG; i++)
        written[i] = false;
    size_t ns = l->n[HIL_MSG_STATE], nc = l->n[HIL_MSG_CTRL];
    if (ns < 2)
        return hb_err_set(e, -ENODATA, "%s: too few states in the log to plot", dir);
    FILE *f = outdir_fopen(dir, "plot.dat", e);
    if (!f)
        return -EIO;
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
    int rc = outdir_fclose(f, dir, "plot.dat", e);
    if (rc < 0)
        return rc;
    static const char script[] =
        TERM "set datafile missing 'nan'\nset grid\nset key top right\nset xlabel 'time (s)'\n"
        "set output 'position.png'\nset ylabel 'position (mm)'\nset title 'Position'\n"
        "plot 'plot.dat' u 1:2 w l lw 2 t 'reference', '' u 1:3 w l t 'table (linear scale)',"
        " '' u 1:4 w l dt 2 t 'motor (encoder)'\n"
        /* A bare `set output` closes the PNG before the next is opened: an output that
         * cannot be opened then leaves /dev/null as the output, not the PNG before. */
        "set output\n"
        "set output 'following_error.png'\nset ylabel 'following error (um)'\n"
        "set title 'Following error (controller)'\nplot 'plot.dat' u 1:5 w l t 'following error'\n"
        "set output\n"
        "set output 'command.png'\nset ylabel 'command (V)'\nset title 'Command voltage'\n"
        "plot 'plot.dat' u 1:6 w l t 'DAC command'\nset output\n";
    /* What gnuplot left is looked at also when it failed: it may have written some. */
    rc = plot_gnuplot(dir, script, e);
    char bad[200] = "";
    struct statvfs vfs;
    bool full = false;
    for (int i = 0; i < PLOT_RUN_NPNG; i++) {
        char path[1200];
        snprintf(path, sizeof path, "%.1000s/%s", dir, plot_run_pngs[i]);
        written[i] = plot_png_whole(path);
        if (!written[i]) {
            /* Asked before the cut file goes and frees its blocks. */
            full |= statvfs(dir, &vfs) == 0 && (vfs.f_bavail == 0 || vfs.f_favail == 0);
            unlink(path);
            snprintf(bad + strlen(bad), sizeof bad - strlen(bad), "%s%s", bad[0] ? ", " : "",
                     plot_run_pngs[i]);
        }
    }
    const char *why = full ? ": its file system is full" : "";
    if (rc < 0) {
        if (bad[0] && e) {
            size_t n = strlen(e->msg);
            snprintf(e->msg + n, sizeof e->msg - n, "; not written whole: %s%s", bad, why);
        }
        return rc;
    }
    if (bad[0])
        return hb_err_set(e, full ? -ENOSPC : -EIO,
                           "gnuplot did not write %s whole in %s (missing, empty or cut "
                           "short%s); what there was of it is removed",
                           bad, dir, why);
    return 0;
}
