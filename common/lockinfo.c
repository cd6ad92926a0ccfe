#include "common/lockinfo.h"

#include <stdio.h>
#include <string.h>
#include <sys/sysmacros.h>

int lockinfo_holder(const struct stat *st)
{
    FILE *f = fopen("/proc/locks", "re");
    if (!f)
        return 0;
    /* "1: FLOCK  ADVISORY  WRITE 1234 00:19:5678 0 EOF": the device as major:minor in
     * hex, the inode in decimal. */
    char line[256];
    int pid = 0;
    while (!pid && fgets(line, sizeof line, f)) {
        char type[16];
        int p;
        unsigned maj, min;
        unsigned long long ino;
        if (sscanf(line, "%*d: %15s %*s %*s %d %x:%x:%llu", type, &p, &maj, &min, &ino) == 5 &&
            !strcmp(type, "FLOCK") && maj == major(st->st_dev) && min == minor(st->st_dev) &&
            ino == (unsigned long long)st->st_ino)
            pid = p;
    }
    fclose(f);
    return pid;
}
