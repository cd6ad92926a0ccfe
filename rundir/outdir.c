#include "rundir/outdir.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <grp.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/lockinfo.h"

/* The names in the directory other than the marker: 0 when there are none, else the
 * count, the first few into list. */
static int other_entries(int fd, const char *marker, bool *has_marker, char *list, size_t len)
{
    *has_marker = false;
    list[0] = 0;
    int dfd = dup(fd);
    DIR *d = dfd >= 0 ? fdopendir(dfd) : NULL;
    if (!d) {
        if (dfd >= 0)
            close(dfd);
        return -errno;
    }
    int n = 0;
    struct dirent *de;
    while ((de = readdir(d))) {
        if (!strcmp(de->d_name, ".") || !strcmp(de->d_name, ".."))
            continue;
        if (!strcmp(de->d_name, marker)) {
            *has_marker = true;
            continue;
        }
        if (n < 3) {
            size_t o = strlen(list);
            snprintf(list + o, len - o, "%s%s", n ? ", " : "", de->d_name);
        }
        n++;
    }
    closedir(d);
    return n;
}

static int claim(struct outdir *d, const char *path, const char *kind,
                 const char *const *inputs, const char *const *outputs, uid_t owner,
                 struct hb_err *e);

int outdir_claim(struct outdir *d, const char *path, const char *kind,
                 const char *const *inputs, const char *const *outputs, struct hb_err *e)
{
    d->fd = -1;
    if (strlen(path) == 0 || strlen(path) > OUTDIR_MAX)
        return claim(d, path, kind, inputs, outputs, geteuid(), e); /* says why */
    int rc = outdir_mkdirs(path);
    if (rc < 0)
        return hb_err_set(e, rc, "cannot create %s: %s", path, strerror(-rc));
    return claim(d, path, kind, inputs, outputs, geteuid(), e);
}

/* The directory itself is made by owner, in a child that has become it, so a link
 * planted in the path can lead the mkdir only where owner may write anyway. Where
 * owner may not write (a parent of root's), root makes it and gives it to owner: only
 * a directory this call made, never one that was there. Its parents are made as
 * outdir_claim makes them. */
static int mkdir_as(const char *path, uid_t owner, gid_t group, struct hb_err *e)
{
    char parent[OUTDIR_MAX + 1];
    snprintf(parent, sizeof parent, "%s", path);
    char *slash = strrchr(parent, '/');
    if (slash && slash != parent) {
        *slash = 0;
        int rc = outdir_mkdirs(parent);
        if (rc < 0)
            return hb_err_set(e, rc, "cannot create %s: %s", parent, strerror(-rc));
    }
    fflush(stdout);
    fflush(stderr);
    pid_t pid = fork();
    if (pid < 0)
        return hb_err_set(e, -errno, "fork: %s", strerror(errno));
    if (pid == 0) {
        if (setgroups(0, NULL) < 0 || setgid(group) < 0 || setuid(owner) < 0)
            _exit(EPERM);
        _exit(mkdir(path, 0755) < 0 && errno != EEXIST ? errno : 0);
    }
    int st;
    while (waitpid(pid, &st, 0) < 0)
        if (errno != EINTR)
            return hb_err_set(e, -errno, "waitpid: %s", strerror(errno));
    int err = WIFEXITED(st) ? WEXITSTATUS(st) : EIO;
    if (err == EACCES) {
        if (mkdir(path, 0755) < 0)
            return hb_err_set(e, -errno, "cannot create %s: %s", path, strerror(errno));
        int fd = open(path, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
        struct stat sb;
        int rc = fd >= 0 && fstat(fd, &sb) == 0 && sb.st_uid == geteuid() &&
                         fchown(fd, owner, group) == 0
                     ? 0
                     : -(errno ? errno : EPERM);
        if (fd >= 0)
            close(fd);
        return rc < 0 ? hb_err_set(e, rc, "cannot give %s to uid %u: %s", path,
                                    (unsigned)owner, strerror(-rc))
                      : 0;
    }
    if (err)
        return hb_err_set(e, -err, "cannot create %s as uid %u: %s", path, (unsigned)owner,
                           strerror(err));
    return 0;
}

int outdir_claim_for(struct outdir *d, const char *path, const char *kind,
                     const char *const *inputs, const char *const *outputs, uid_t owner,
                     gid_t group, struct hb_err *e)
{
    d->fd = -1;
    if (owner == geteuid())
        return outdir_claim(d, path, kind, inputs, outputs, e);
    if (strlen(path) == 0 || strlen(path) > OUTDIR_MAX)
        return claim(d, path, kind, inputs, outputs, owner, e); /* says why */
    int rc = mkdir_as(path, owner, group, e);
    return rc < 0 ? rc : claim(d, path, kind, inputs, outputs, owner, e);
}

static int claim(struct outdir *d, const char *path, const char *kind,
                 const char *const *inputs, const char *const *outputs, uid_t owner,
                 struct hb_err *e)
{
    d->fd = -1;
    d->path[0] = 0;
    size_t plen = strlen(path);
    if (plen == 0 || plen > OUTDIR_MAX)
        return hb_err_set(
            e, -ENAMETOOLONG,
            "--out: the directory name is %zu characters long; it must have 1 to "
            "%d (the files inside it get longer names)",
            plen, OUTDIR_MAX);
    memcpy(d->path, path, plen + 1);
    int rc;
    int fd = open(path, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0) {
        int err = errno;
        struct stat ls;
        /* O_DIRECTORY | O_NOFOLLOW on a link says ENOTDIR (or ELOOP): tell which. */
        if (err == ELOOP || (err == ENOTDIR && lstat(path, &ls) == 0 && S_ISLNK(ls.st_mode)))
            return hb_err_set(e, -ELOOP,
                               "%s is a symbolic link: give the directory it points to, if you "
                               "mean it",
                               path);
        return hb_err_set(e, -err, "%s: %s", path, strerror(err));
    }
    struct stat st;
    if (fstat(fd, &st) < 0) {
        rc = hb_err_set(e, -errno, "%s: fstat: %s", path, strerror(errno));
        goto fail;
    }
    /* Another user's directory, or one everybody may write to: files could be planted
     * in it while we write. */
    if (st.st_uid != owner || (st.st_mode & S_IWOTH)) {
        rc = hb_err_set(e, -EPERM,
                         owner == geteuid()
                             ? "%s: owned by uid %u with mode %04o: an output directory must be "
                               "yours and not writable by every user (choose another --out)"
                             : "%s: owned by uid %u with mode %04o: the bench runs as uid %u, "
                               "whose the directory must be (a new one is made so; choose "
                               "another --out)",
                         path, (unsigned)st.st_uid, (unsigned)(st.st_mode & 07777),
                         (unsigned)owner);
        goto fail;
    }
    if (flock(fd, LOCK_EX | LOCK_NB) < 0) {
        int err = errno;
        if (err == EWOULDBLOCK)
            rc = hb_err_set(e, -EBUSY,
                             "%s is in use: pid %d is writing its results there (one command "
                             "at a time; choose another --out)",
                             path, lockinfo_holder(&st));
        else
            rc = hb_err_set(e, -err, "%s: flock: %s", path, strerror(err));
        goto fail;
    }
    char marker[32], list[300];
    snprintf(marker, sizeof marker, ".hil-%s", kind);
    bool has_marker;
    int n = other_entries(fd, marker, &has_marker, list, sizeof list);
    if (n < 0) {
        rc = hb_err_set(e, n, "%s: %s", path, strerror(-n));
        goto fail;
    }
    if (n > 0 && !has_marker) {
        rc = hb_err_set(e, -ENOTEMPTY,
                         "%s is not empty (%s%s) and not a %s directory (no %s): its files are "
                         "not ours to overwrite; choose a new or empty --out",
                         path, list, n > 3 ? ", ..." : "", kind, marker);
        goto fail;
    }
    for (int i = 0; inputs && inputs[i]; i++) {
        struct stat in;
        if (stat(inputs[i], &in) < 0)
            continue;
        for (int j = 0; outputs && outputs[j]; j++) {
            struct stat out;
            if (fstatat(fd, outputs[j], &out, AT_SYMLINK_NOFOLLOW) == 0 &&
                out.st_dev == in.st_dev && out.st_ino == in.st_ino) {
                rc = hb_err_set(e, -EEXIST,
                                 "%s/%s is %s, an input of this run: it would be overwritten; "
                                 "choose another --out",
                                 path, outputs[j], inputs[i]);
                goto fail;
            }
        }
    }
    /* What an earlier command left goes: a link is removed, not followed. */
    for (int j = 0; outputs && outputs[j]; j++)
        if (unlinkat(fd, outputs[j], 0) < 0 && errno != ENOENT) {
            rc = hb_err_set(e, -errno, "%s/%s: cannot remove the old one: %s", path,
                             outputs[j], strerror(errno));
            goto fail;
        }
    if (!has_marker) {
        int mfd =
            openat(fd, marker, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
        const char text[] = "hilbench: this directory holds results that hil writes and "
                            "rewrites\n";
        if (mfd < 0 || write(mfd, text, sizeof text - 1) != (ssize_t)(sizeof text - 1)) {
            rc = hb_err_set(e, -errno, "%s/%s: %s", path, marker, strerror(errno));
            if (mfd >= 0)
                close(mfd);
            goto fail;
        }
        close(mfd);
    }
    d->fd = fd;
    return 0;
fail:
    close(fd);
    return rc;
}

/* An output stream that keeps the errno of its first failed write. glibc drops a buffer
 * it could not write, and a later fflush or fclose then succeeds: only ferror is left,
 * and the reason (a full disk) would be lost. Its close hands the errno to fclose. */
struct ofile {
    int fd;
    int err;
};

static ssize_t ofile_write(void *cookie, const char *buf, size_t n)
{
    struct ofile *o = cookie;
    size_t done = 0;
    while (done < n) {
        ssize_t w = write(o->fd, buf + done, n - done);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0) {
            if (!o->err)
                o->err = w < 0 ? errno : EIO;
            break;
        }
        done += (size_t)w;
    }
    return (ssize_t)done; /* short: stdio takes it as an error, and so do we */
}

static int ofile_close(void *cookie)
{
    struct ofile *o = cookie;
    int err = o->err;
    if (close(o->fd) < 0 && !err)
        err = errno;
    free(o);
    errno = err;
    return err ? -1 : 0;
}

FILE *outdir_fopen(const char *dir, const char *name, struct hb_err *e)
{
    char path[OUTDIR_MAX + 128];
    if ((size_t)snprintf(path, sizeof path, "%s/%s", dir, name) >= sizeof path) {
        hb_err_set(e, -ENAMETOOLONG, "%s/%s: name too long", dir, name);
        return NULL;
    }
    if (unlink(path) < 0 && errno != ENOENT) {
        hb_err_set(e, -errno, "%s: cannot replace it: %s", path, strerror(errno));
        return NULL;
    }
    int fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0) {
        hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
        return NULL;
    }
    struct ofile *o = malloc(sizeof *o);
    FILE *f =
        o ? fopencookie(o, "w",
                        (cookie_io_functions_t){.write = ofile_write, .close = ofile_close})
          : NULL;
    if (!f) {
        hb_err_set(e, -ENOMEM, "%s: out of memory", path);
        free(o);
        close(fd);
        unlink(path);
        return NULL;
    }
    *o = (struct ofile){.fd = fd};
    return f;
}

int outdir_fclose(FILE *f, const char *dir, const char *name, struct hb_err *e)
{
    bool seen = ferror(f) != 0;
    errno = 0;
    int err = fclose(f) != 0 ? (errno ? errno : EIO) : seen ? EIO : 0;
    if (!err)
        return 0;
    /* A file cut short is no result: it goes, so that what is there was written whole. */
    char path[OUTDIR_MAX + 128];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    unlink(path);
    const char *en = strerrorname_np(err);
    return hb_err_set(e, -err, "cannot write %s: %s (%s); removed what was written of it",
                       path, strerror(err), en ? en : "?");
}

void outdir_release(struct outdir *d)
{
    if (d->fd >= 0)
        close(d->fd);
    d->fd = -1;
}

int outdir_mkdirs(const char *dir)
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
