#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "hil/hil.h"

void hil_child_detach(const char *log, int oflags)
{
    int fd = open(log, O_WRONLY | O_CREAT | O_APPEND | oflags, 0644);
    if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
        close(fd);
    }
    setpgid(0, 0);
    signal(SIGINT, SIG_IGN);
}

int hil_mkdirs(const char *dir)
{
    char p[1024];
    /* An empty name has no p[1] to start at; a cut one would be another directory. */
    if (!dir[0])
        return -ENOENT;
    if ((size_t)snprintf(p, sizeof p, "%s", dir) >= sizeof p)
        return -ENAMETOOLONG;
    for (char *s = p + 1; *s; s++) {
        if (*s != '/')
            continue;
        *s = 0;
        if (mkdir(p, 0755) < 0 && errno != EEXIST)
            return -errno;
        *s = '/';
    }
    if (mkdir(p, 0755) < 0 && errno != EEXIST)
        return -errno;
    return 0;
}

int hil_plant_set(struct conf *sets, const char *arg, struct hil_err *e)
{
    const char *eq = strchr(arg, '=');
    const char *dot = eq ? memchr(arg, '.', (size_t)(eq - arg)) : NULL;
    if (!eq || !dot)
        return hil_err_set(
            e, -EINVAL,
            "--set %s: expected plant.KEY=VALUE, as hil run takes it (e.g. --set "
            "plant.mass_kg=80)",
            arg);
    if ((size_t)(dot - arg) != strlen("plant") || strncmp(arg, "plant", 5))
        return hil_err_set(e, -EINVAL,
                           "--set %s: only the plant parameters (plant.KEY=VALUE) apply here",
                           arg);
    return conf_set(sets, arg, e);
}
