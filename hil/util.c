#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "hil/commands.h"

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

int hil_plant_set(struct conf *sets, const char *arg, struct hb_err *e)
{
    const char *eq = strchr(arg, '=');
    const char *dot = eq ? memchr(arg, '.', (size_t)(eq - arg)) : NULL;
    if (!eq || !dot)
        return hb_err_set(
            e, -EINVAL,
            "--set %s: expected plant.KEY=VALUE, as hil run takes it (e.g. --set "
            "plant.mass_kg=80)",
            arg);
    if ((size_t)(dot - arg) != strlen("plant") || strncmp(arg, "plant", 5))
        return hb_err_set(e, -EINVAL,
                           "--set %s: only the plant parameters (plant.KEY=VALUE) apply here",
                           arg);
    return conf_set(sets, arg, e);
}
