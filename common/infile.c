#include "common/infile.h"

#include <errno.h>
#include <fcntl.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static const char *kind_of(mode_t m)
{
    if (S_ISDIR(m))
        return "a directory";
    if (S_ISCHR(m))
        return "a character device";
    if (S_ISBLK(m))
        return "a block device";
    if (S_ISFIFO(m))
        return "a FIFO";
    if (S_ISSOCK(m))
        return "a socket";
    return "not a regular file";
}

/* The descriptor of a checked input, or negative errno. O_NONBLOCK: opening a FIFO
 * with no writer must not hang before fstat can tell what it is. own: infile_read_own. */
static int open_checked(const char *path, int64_t max_bytes, int64_t *size, bool own,
                        struct hb_err *e)
{
    int fd;
    do
        fd = open(path, O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY | (own ? O_NOFOLLOW : 0));
    while (fd < 0 && errno == EINTR);
    if (fd < 0 && own && errno == ELOOP)
        return hb_err_set(e, -ELOOP,
                           "%s: is a symbolic link: not followed (this file is one we wrote, "
                           "a regular file)",
                           path);
    if (fd < 0)
        return hb_err_set(e, -errno, "%s: cannot open: %s", path, strerror(errno));
    struct stat st;
    if (fstat(fd, &st) < 0) {
        int err = errno;
        close(fd);
        return hb_err_set(e, -err, "%s: fstat: %s", path, strerror(err));
    }
    if (own && st.st_uid != geteuid()) {
        close(fd);
        return hb_err_set(e, -EPERM, "%s: owned by uid %u, not by us (uid %u): not read", path,
                           (unsigned)st.st_uid, (unsigned)geteuid());
    }
    if (!S_ISREG(st.st_mode)) {
        close(fd);
        return hb_err_set(e, S_ISDIR(st.st_mode) ? -EISDIR : -EINVAL, "%s: is %s, not a file",
                           path, kind_of(st.st_mode));
    }
    /* Size 0 is an empty file, or a pseudo-file of /proc or /sys whose size says
     * nothing (/proc/kmsg would block a read forever): nothing to read either way. */
    if (st.st_size == 0) {
        close(fd);
        return hb_err_set(e, -EINVAL, "%s: is empty (0 bytes)", path);
    }
    if ((int64_t)st.st_size > max_bytes) {
        close(fd);
        return hb_err_set(e, -EFBIG,
                           "%s: %lld bytes, larger than the %lld this input may have", path,
                           (long long)st.st_size, (long long)max_bytes);
    }
    /* Regular files never block; reads of the checked file are plain reads. */
    int fl = fcntl(fd, F_GETFL);
    if (fl >= 0)
        fcntl(fd, F_SETFL, fl & ~O_NONBLOCK);
    if (size)
        *size = (int64_t)st.st_size;
    return fd;
}

int infile_open(FILE **f, const char *path, int64_t max_bytes, int64_t *size, struct hb_err *e)
{
    *f = NULL;
    int fd = open_checked(path, max_bytes, size, false, e);
    if (fd < 0)
        return fd;
    *f = fdopen(fd, "r");
    if (!*f) {
        int err = errno;
        close(fd);
        return hb_err_set(e, -err, "%s: %s", path, strerror(err));
    }
    return 0;
}

static int read_checked(const char *path, int64_t max_bytes, bool own, uint8_t **buf,
                        size_t *len, struct hb_err *e)
{
    *buf = NULL;
    *len = 0;
    int64_t size;
    int fd = open_checked(path, max_bytes, &size, own, e);
    if (fd < 0)
        return fd;
    /* The file may grow after fstat: read at most max_bytes + 1 to notice. */
    size_t cap = (size_t)size + 1, n = 0;
    uint8_t *b = malloc(cap + 1);
    int rc = 0;
    if (!b) {
        rc = hb_err_set(e, -ENOMEM, "%s: out of memory for %lld bytes", path, (long long)size);
        goto out;
    }
    for (;;) {
        if (n == cap) {
            if ((int64_t)cap > max_bytes) {
                rc =
                    hb_err_set(e, -EFBIG, "%s: grew beyond the %lld bytes this input may have",
                                path, (long long)max_bytes);
                goto out;
            }
            size_t ncap = cap * 2 > (size_t)max_bytes + 1 ? (size_t)max_bytes + 1 : cap * 2;
            uint8_t *nb = realloc(b, ncap + 1);
            if (!nb) {
                rc = hb_err_set(e, -ENOMEM, "%s: out of memory", path);
                goto out;
            }
            b = nb;
            cap = ncap;
        }
        ssize_t r = read(fd, b + n, cap - n);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0) {
            rc = hb_err_set(e, -EIO, "%s: read: %s", path, strerror(errno));
            goto out;
        }
        if (r == 0)
            break;
        n += (size_t)r;
    }
    b[n] = 0;
    *buf = b;
    *len = n;
    b = NULL;
out:
    free(b);
    close(fd);
    return rc;
}

int infile_read(const char *path, int64_t max_bytes, uint8_t **buf, size_t *len,
                struct hb_err *e)
{
    return read_checked(path, max_bytes, false, buf, len, e);
}

int infile_read_own(const char *path, int64_t max_bytes, uint8_t **buf, size_t *len,
                    struct hb_err *e)
{
    return read_checked(path, max_bytes, true, buf, len, e);
}
