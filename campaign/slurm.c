/* campaign: a campaign as a Slurm job array (sbatch, squeue). */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "campaign/campaign.h"
#include "rundir/outdir.h"

/* Runs argv (found on PATH), its stdout and stderr into out. Returns the exit status
 * (0..255, 128+signal) or negative errno when it cannot be started. */
static int capture(char *const argv[], char *out, size_t len)
{
    int fd[2];
    if (pipe(fd) < 0)
        return -errno;
    fflush(stdout);
    fflush(stderr);
    pid_t p = fork();
    if (p < 0) {
        int rc = -errno;
        close(fd[0]);
        close(fd[1]);
        return rc;
    }
    if (p == 0) {
        dup2(fd[1], 1);
        dup2(fd[1], 2);
        close(fd[0]);
        close(fd[1]);
        execvp(argv[0], argv);
        dprintf(2, "%s: %s\n", argv[0], strerror(errno));
        _exit(127);
    }
    close(fd[1]);
    size_t n = 0;
    for (;;) {
        char buf[512];
        ssize_t r = read(fd[0], buf, sizeof buf);
        if (r < 0 && errno == EINTR)
            continue;
        if (r <= 0)
            break;
        size_t k = (size_t)r < len - 1 - n ? (size_t)r : len - 1 - n;
        memcpy(out + n, buf, k);
        n += k;
    }
    out[n] = 0;
    close(fd[0]);
    int st;
    while (waitpid(p, &st, 0) < 0)
        if (errno != EINTR)
            return -errno;
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

/* s as one sh word: '...' with every ' written '\''. Returns 0, or -ENAMETOOLONG
 * when it does not fit (a path cut short would name another directory). */
static int sh_quote(const char *s, char *out, size_t len)
{
    size_t n = 0;
    if (len < 3)
        return -ENAMETOOLONG;
    out[n++] = '\'';
    for (; *s; s++) {
        if (n + 6 > len)
            return -ENAMETOOLONG;
        if (*s == '\'') {
            memcpy(out + n, "'\\''", 4);
            n += 4;
        } else
            out[n++] = *s;
    }
    out[n++] = '\'';
    out[n] = 0;
    return 0;
}

/* sbatch's --output is a pattern (%A the job, %a the array task): a % of the path
 * itself is written %%. A backslash anywhere makes Slurm drop every backslash and
 * expand nothing (slurmstepd's fname.c), so all tasks would write one file of another
 * name: campaign_slurm_path_check refuses it. Returns 0, -EINVAL or -ENAMETOOLONG. */
static int slurm_pattern_escape(const char *s, char *out, size_t len)
{
    size_t n = 0;
    for (; *s; s++) {
        if (*s == '\\')
            return -EINVAL;
        if (n + 3 > len)
            return -ENAMETOOLONG;
        if (*s == '%')
            out[n++] = '%';
        out[n++] = *s;
    }
    if (n + 1 > len)
        return -ENAMETOOLONG;
    out[n] = 0;
    return 0;
}

int campaign_slurm_path_check(const char *what, const char *path, struct hb_err *e)
{
    int rc = campaign_text_check(what, path, e);
    if (rc < 0)
        return rc;
    if (strchr(path, '\\'))
        return hb_err_set(e, -EINVAL,
                           "%s \"%s\" has a backslash: sbatch would then expand no %%A or %%a "
                           "in its --output, and every array task would write one file "
                           "(choose another --out)",
                           what, path);
    return 0;
}

void campaign_slurm_job(const char *dir, char *jobid, size_t len)
{
    char path[1200];
    snprintf(path, sizeof path, "%s/slurm/job", dir);
    jobid[0] = 0;
    FILE *f = campaign_fopen_read(path);
    if (!f)
        return;
    if (fgets(jobid, (int)len, f))
        jobid[strcspn(jobid, "\n; ")] = 0;
    fclose(f);
}

int campaign_slurm_submit(const struct campaign_slurm *s, char *jobid, size_t len,
                          struct hb_err *e)
{
    char dir[PATH_MAX], cwd[PATH_MAX], sd[PATH_MAX + 16];
    if (!realpath(s->dir, dir) || !getcwd(cwd, sizeof cwd))
        return hb_err_set(e, -errno, "%s: %s", s->dir, strerror(errno));
    /* What goes into the script, checked as it will be written there: the directory
     * resolved (a link to a name with a newline in it is as bad as the name). */
    int rc;
    if ((rc = campaign_slurm_path_check("the campaign directory", dir, e)) < 0 ||
        (rc = campaign_text_check("the hil executable", s->hil_exe, e)) < 0)
        return rc;
    snprintf(sd, sizeof sd, "%s/slurm", dir);
    rc = outdir_mkdirs(sd);
    if (rc < 0)
        return hb_err_set(e, rc, "%s: %s", sd, strerror(-rc));
    /* Each submission its own todo list and script, kept for the record. */
    int k = 1;
    char todo[PATH_MAX + 64], script[PATH_MAX + 64];
    for (;; k++) {
        snprintf(todo, sizeof todo, "%s/todo-%d.txt", sd, k);
        if (access(todo, F_OK) < 0)
            break;
    }
    snprintf(script, sizeof script, "%s/job-%d.sh", sd, k);
    char todo_name[32], script_name[32];
    snprintf(todo_name, sizeof todo_name, "todo-%d.txt", k);
    snprintf(script_name, sizeof script_name, "job-%d.sh", k);
    static char q_exe[4 * PATH_MAX + 3], q_dir[4 * PATH_MAX + 3], q_todo[4 * PATH_MAX + 300];
    static char out_pat[2 * PATH_MAX + 64];
    if (sh_quote(s->hil_exe, q_exe, sizeof q_exe) < 0 ||
        sh_quote(dir, q_dir, sizeof q_dir) < 0 || sh_quote(todo, q_todo, sizeof q_todo) < 0)
        return hb_err_set(e, -ENAMETOOLONG, "%s: too long for the job script", dir);
    if (slurm_pattern_escape(sd, out_pat, sizeof out_pat - 32) < 0)
        return hb_err_set(e, -ENAMETOOLONG, "%s: too long for sbatch's --output", dir);
    strcat(out_pat, "/task-%A_%a.out");
    /* outdir_fopen: each made afresh, never through a link at its name. */
    FILE *f = outdir_fopen(sd, todo_name, e);
    if (!f)
        return -EIO;
    for (int i = 0; i < s->ntodo; i++)
        fprintf(f, "%d\n", s->todo[i]);
    if ((rc = outdir_fclose(f, sd, todo_name, e)) < 0)
        return rc;
    int tasks = s->tasks < 1 ? 1 : s->tasks > s->ntodo ? s->ntodo : s->tasks;
    if (!(f = outdir_fopen(sd, script_name, e)))
        return -EIO;
    /* The #SBATCH lines first: sbatch reads them up to the first command. They take no
     * quotes, so nothing of the user's goes into them; the paths are on the command
     * line, quoted, and in a comment, quoted too for copying (no control character can
     * end the comment's line: checked above). */
    fprintf(f,
            "#!/bin/sh\n"
            "#SBATCH --job-name=hil-campaign\n"
            "#SBATCH --array=0-%d\n"
            "#SBATCH --ntasks=1\n"
            "# Written by hil campaign --slurm: %d cases of %s in %d array tasks.\n"
            "exec %s campaign --worker %s --todo %s --task \"$SLURM_ARRAY_TASK_ID\" "
            "--tasks %d --engine %s --jobs \"${SLURM_CPUS_PER_TASK:-1}\" --case-timeout %g\n",
            tasks - 1, s->ntodo, q_dir, tasks, q_exe, q_dir, q_todo, tasks,
            campaign_engine_name(s->engine), s->case_timeout_s);
    if ((rc = outdir_fclose(f, sd, script_name, e)) < 0)
        return rc;
    static char chdir_opt[PATH_MAX + 16], output_opt[sizeof out_pat + 16];
    snprintf(chdir_opt, sizeof chdir_opt, "--chdir=%s", cwd);
    snprintf(output_opt, sizeof output_opt, "--output=%s", out_pat);
    char *argv[80];
    int n = 0;
    argv[n++] = "sbatch";
    argv[n++] = "--parsable";
    argv[n++] = chdir_opt;
    argv[n++] = output_opt;
    char opts[1024] = "";
    if (s->sbatch_opts)
        snprintf(opts, sizeof opts, "%s", s->sbatch_opts);
    for (char *t = strtok(opts, " \t"); t && n < 76; t = strtok(NULL, " \t"))
        argv[n++] = t;
    argv[n++] = script;
    argv[n] = NULL;
    char reply[2048];
    rc = capture(argv, reply, sizeof reply);
    if (rc < 0)
        return hb_err_set(e, rc, "sbatch: cannot run it: %s (is slurm-client installed?)",
                           strerror(-rc));
    if (rc != 0)
        return hb_err_set(e, -EIO, "sbatch %s failed (exit %d): %s", script, rc, reply);
    /* --parsable: "jobid" or "jobid;cluster" */
    char *id = reply;
    while (*id == ' ' || *id == '\n')
        id++;
    id[strcspn(id, ";\n ")] = 0;
    if (!*id)
        return hb_err_set(e, -EIO, "sbatch printed no job id");
    snprintf(jobid, len, "%s", id);
    if (!(f = outdir_fopen(sd, "job", e)))
        return -EIO;
    fprintf(f, "%s %s\n", jobid, todo);
    return outdir_fclose(f, sd, "job", e);
}

int campaign_slurm_active(const char *jobid, struct hb_err *e)
{
    char *argv[] = {"squeue", "-h", "-j", (char *)jobid, "-o", "%i %T", NULL};
    char out[16384];
    int rc = capture(argv, out, sizeof out);
    if (rc < 0)
        return hb_err_set(e, rc, "squeue: %s", strerror(-rc));
    if (rc != 0) {
        /* A job that ended long ago is no longer known to the controller. */
        if (strstr(out, "Invalid job id"))
            return 0;
        return hb_err_set(e, -EIO, "squeue -j %s failed (exit %d): %s", jobid, rc, out);
    }
    int n = 0;
    for (char *l = strtok(out, "\n"); l; l = strtok(NULL, "\n"))
        if (*l && !strstr(l, "COMPLETED") && !strstr(l, "CANCELLED") && !strstr(l, "FAILED"))
            n++;
    return n;
}

int campaign_slurm_slice(const char *todo_path, int task, int tasks, int **out,
                         struct hb_err *e)
{
    if (tasks < 1 || task < 0 || task >= tasks)
        return hb_err_set(e, -EINVAL, "task %d of %d", task, tasks);
    FILE *f = fopen(todo_path, "r");
    if (!f)
        return hb_err_set(e, -errno, "%s: %s", todo_path, strerror(errno));
    size_t cap = 64, n = 0;
    int *v = malloc(cap * sizeof *v);
    long pos = 0;
    int i, rc = 0;
    while (v && fscanf(f, "%d", &i) == 1) {
        if (pos++ % tasks != task)
            continue;
        if (n == cap) {
            int *w = realloc(v, 2 * cap * sizeof *v);
            if (!w) {
                free(v);
                v = NULL;
                break;
            }
            v = w;
            cap *= 2;
        }
        v[n++] = i;
    }
    if (!v)
        rc = hb_err_set(e, -ENOMEM, "out of memory");
    else if (!feof(f)) {
        free(v);
        rc = hb_err_set(e, -EINVAL, "%s: not a list of case numbers", todo_path);
    }
    fclose(f);
    if (rc < 0)
        return rc;
    *out = v;
    return (int)n;
}
