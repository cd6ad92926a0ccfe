/* F_OFD_SETLK; the HAL component is built without the bench's -D_GNU_SOURCE. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include "shm/seg.h"

#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <pwd.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/file.h>
#include <sys/fsuid.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "common/lockinfo.h"

/* Where POSIX shared memory lives on Linux (glibc's shm_open opens the same path). The
 * segments are opened here directly so that O_NOFOLLOW and the checks on the open
 * descriptor are visible, not an implementation detail of the C library. */
#define SHM_DIR "/dev/shm"

/* Opens /dev/shm<name> read-write; flags may add O_CREAT | O_EXCL. O_NOFOLLOW: a
 * symbolic link planted under the name is refused (ELOOP), not followed; O_NONBLOCK:
 * a FIFO planted there does not block the open. Returns the fd or negative errno. */
static int seg_open(const char *name, int flags)
{
    char path[sizeof SHM_DIR + SHM_NAME_MAX];
    if (name[0] != '/' || strchr(name + 1, '/') ||
        (size_t)snprintf(path, sizeof path, "%s%s", SHM_DIR, name) >= sizeof path)
        return -EINVAL;
    int fd;
    do
        fd = open(path, O_RDWR | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK | flags, 0600);
    while (fd < 0 && errno == EINTR);
    return fd < 0 ? -errno : fd;
}

static void owner_name(uid_t uid, char *buf, size_t len)
{
    struct passwd pw, *res = NULL;
    char tmp[1024];
    if (getpwuid_r(uid, &pw, tmp, sizeof tmp, &res) == 0 && res)
        snprintf(buf, len, "%u (%s)", (unsigned)uid, res->pw_name);
    else
        snprintf(buf, len, "%u", (unsigned)uid);
}

uid_t shm_seg_uid(void)
{
    /* setfsuid with an invalid uid changes nothing and returns the current one. */
    return (uid_t)setfsuid((uid_t)-1);
}

/* 0 when fd is a regular file owned by us with mode 0600, else -EPERM naming what it
 * is and the way out. st gets the file's status. */
static int check_owner(int fd, const char *name, struct stat *st, struct hb_err *e)
{
    if (fstat(fd, st) < 0)
        return hb_err_set(e, -errno, "%s: fstat: %s", name, strerror(errno));
    if (!S_ISREG(st->st_mode))
        return hb_err_set(
            e, -EPERM,
            "%s: is not a regular file (mode %06o): not a segment of ours; remove "
            "it (rm %s%s) or choose another --instance",
            name, (unsigned)st->st_mode, SHM_DIR, name);
    uid_t self = shm_seg_uid();
    if (st->st_uid != self || (st->st_mode & 07777) != 0600) {
        char who[96], me[96];
        owner_name(st->st_uid, who, sizeof who);
        owner_name(self, me, sizeof me);
        return hb_err_set(
            e, -EPERM,
            "%s: owned by uid %s with mode %04o, but a segment is used only when "
            "it is yours (uid %s) with mode 0600; another user's, or planted: not "
            "used. If it is stale, remove it (rm %s%s), or choose another --instance",
            name, who, (unsigned)(st->st_mode & 07777), me, SHM_DIR, name);
    }
    return 0;
}

/* Takes the exclusive lock without waiting: 0, -EWOULDBLOCK (held), or negative errno. */
static int try_lock(int fd)
{
    int rc;
    do
        rc = flock(fd, LOCK_EX | LOCK_NB);
    while (rc < 0 && errno == EINTR);
    return rc < 0 ? -errno : 0;
}

int shm_name(char *out, size_t outlen, const char *instance, const char *what,
             struct hb_err *e)
{
    if (!instance[0])
        return hb_err_set(e, -EINVAL, "instance name is empty");
    /* No '.': it separates the instance from the segment's own name, and an
     * instance "a" must not own the segments of an instance "a.b". */
    for (const char *p = instance; *p; p++)
        if (!isalnum((unsigned char)*p) && *p != '-' && *p != '_')
            return hb_err_set(e, -EINVAL,
                               "instance name '%s': use only letters, digits, '-' and '_'",
                               instance);
    int n = snprintf(out, outlen, "/hil.%s.%s", instance, what);
    if (n < 0 || (size_t)n >= outlen || (size_t)n >= SHM_NAME_MAX)
        return hb_err_set(e, -EINVAL, "segment name /hil.%s.%s is too long (at most %d)",
                           instance, what, SHM_NAME_MAX - 1);
    return 0;
}

int shm_pid_alive(int32_t pid)
{
    if (pid <= 0)
        return 0;
    if (kill(pid, 0) < 0 && errno == ESRCH)
        return 0;
    /* A zombie still answers kill(); it is dead for our purposes. */
    char path[64], buf[256];
    snprintf(path, sizeof path, "/proc/%d/stat", (int)pid);
    FILE *f = fopen(path, "r");
    if (!f)
        return 1; /* no /proc: trust kill() */
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = 0;
    const char *rp = strrchr(buf, ')');
    if (rp && rp[1] == ' ' && (rp[2] == 'Z' || rp[2] == 'X'))
        return 0;
    return 1;
}

static const char *kind_of_magic(uint64_t magic)
{
    if (magic == SHM_MAGIC_RING)
        return "ring";
    if (magic == SHM_MAGIC_CLOCK)
        return "clock";
    if (magic == SHM_MAGIC_CKPT)
        return "checkpoint";
    return NULL;
}

static void write_header(void *base, const char *name, const struct shm_seg_spec *sp)
{
    struct shm_seg_hdr *h = base;
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    h->magic = sp->magic;
    h->version = sp->version;
    h->hdr_size = sp->hdr_size;
    h->total_size = sp->total_size;
    h->slot_size = sp->slot_size;
    h->capacity = sp->capacity;
    h->creator_pid = (int32_t)getpid();
    h->created_ns = (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
    snprintf(h->name, sizeof h->name, "%s", name);
}

/* What is wrong with an existing segment's header compared with spec, or NULL when
 * it has the same layout. */
static const char *layout_diff(const struct shm_seg_hdr *h, off_t file_size,
                               const struct shm_seg_spec *sp, char *buf, size_t len)
{
    if (h->magic != sp->magic)
        snprintf(buf, len, "it is not a %s segment", sp->kind);
    else if (h->version != sp->version)
        snprintf(buf, len, "layout version %u, expected %u", h->version, sp->version);
    else if (h->slot_size != sp->slot_size)
        snprintf(buf, len, "slot size %u, expected %u", h->slot_size, sp->slot_size);
    else if (h->capacity != sp->capacity)
        snprintf(buf, len, "capacity %u, expected %u", h->capacity, sp->capacity);
    else if (h->total_size != sp->total_size || (uint64_t)file_size != sp->total_size)
        snprintf(buf, len, "size %lld, expected %llu", (long long)file_size,
                 (unsigned long long)sp->total_size);
    else
        return NULL;
    return buf;
}

static void keep_lock(struct shm_seg *s, int fd)
{
    s->locked = true;
    s->lock_fd = fd;
    s->has_rec_fd = true;
    s->rec_fd = fd;
}

int shm_seg_hold(struct shm_seg *s, uint64_t off, uint64_t len)
{
    if (!s->has_rec_fd)
        return -EBADF;
    struct flock fl = {.l_type = F_WRLCK, .l_whence = SEEK_SET, .l_start = (off_t)off,
                       .l_len = (off_t)len};
    if (fcntl(s->rec_fd, F_OFD_SETLK, &fl) == 0)
        return 0;
    return errno == EAGAIN || errno == EACCES ? -EBUSY : -errno;
}

int shm_seg_held(const struct shm_seg *s, uint64_t off, uint64_t len)
{
    if (!s->has_rec_fd)
        return -EBADF;
    struct flock fl = {.l_type = F_WRLCK, .l_whence = SEEK_SET, .l_start = (off_t)off,
                       .l_len = (off_t)len};
    if (fcntl(s->rec_fd, F_OFD_GETLK, &fl) < 0)
        return -errno;
    return fl.l_type != F_UNLCK;
}

void shm_seg_unhold(struct shm_seg *s, uint64_t off, uint64_t len)
{
    if (!s->has_rec_fd)
        return;
    struct flock fl = {.l_type = F_UNLCK, .l_whence = SEEK_SET, .l_start = (off_t)off,
                       .l_len = (off_t)len};
    fcntl(s->rec_fd, F_OFD_SETLK, &fl);
}

int shm_seg_create(struct shm_seg *s, const char *name, const struct shm_seg_spec *sp,
                   struct hb_err *e)
{
    memset(s, 0, sizeof *s);
    if (strlen(name) >= SHM_NAME_MAX)
        return hb_err_set(e, -EINVAL, "segment name %s too long", name);
    if (sp->total_size < sizeof(struct shm_seg_hdr) || sp->hdr_size < sizeof(struct shm_seg_hdr))
        return hb_err_set(e, -EINVAL, "%s: layout smaller than its header", name);

    int result = 0;
    int fd = seg_open(name, O_CREAT | O_EXCL);
    if (fd == -EEXIST) {
        fd = seg_open(name, 0);
        if (fd < 0)
            return hb_err_set(
                e, fd,
                "%s: exists but cannot be opened: %s (another user's segment, or "
                "a link; remove it (rm %s%s) or choose another --instance)",
                name, strerror(-fd), SHM_DIR, name);
        struct stat st;
        int rc = check_owner(fd, name, &st, e);
        if (rc < 0) {
            close(fd);
            return rc;
        }
        struct shm_seg_hdr old = {0};
        if ((size_t)st.st_size >= sizeof old) {
            void *m = mmap(NULL, sizeof old, PROT_READ, MAP_SHARED, fd, 0);
            if (m != MAP_FAILED) {
                memcpy(&old, m, sizeof old);
                munmap(m, sizeof old);
            }
        }
        /* Alive is what holds the lock, not what the header's pid says. */
        rc = try_lock(fd);
        if (rc < 0) {
            int holder = rc == -EWOULDBLOCK ? lockinfo_holder(&st) : 0;
            close(fd);
            if (rc != -EWOULDBLOCK)
                return hb_err_set(e, rc, "%s: flock: %s", name, strerror(-rc));
            return hb_err_set(e, -EEXIST,
                               "%s is in use: pid %d holds it (another bench with the same "
                               "instance name? use --instance)",
                               name, holder);
        }
        char why[160];
        const char *diff = old.ready == SHM_SEG_READY
                               ? layout_diff(&old, st.st_size, sp, why, sizeof why)
                               : "it was never completely initialised";
        if (!diff) {
            /* Same layout: reset it in place (we hold its lock now). */
            void *m = mmap(NULL, sp->total_size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
            if (m == MAP_FAILED) {
                int err = errno;
                close(fd);
                return hb_err_set(e, -err, "%s: mmap: %s", name, strerror(err));
            }
            atomic_store_explicit(&((struct shm_seg_hdr *)m)->ready, 0, memory_order_relaxed);
            memset(m, 0, sp->total_size);
            write_header(m, name, sp);
            atomic_store_explicit(&((struct shm_seg_hdr *)m)->ready, SHM_SEG_READY,
                                  memory_order_release);
            s->base = m;
            s->size = sp->total_size;
            snprintf(s->name, sizeof s->name, "%s", name);
            keep_lock(s, fd);
            hb_err_set(e, SHM_SEG_REUSED,
                        "%s: reusing a stale segment left by pid %d (no process holds it), "
                        "same layout; its contents were reset",
                        name, (int)old.creator_pid);
            return SHM_SEG_REUSED;
        }
        shm_unlink(name);
        close(fd);
        hb_err_set(e, SHM_SEG_REPLACED,
                    "%s: replacing a stale segment left by pid %d (no process holds it): %s",
                    name, (int)old.creator_pid, diff);
        result = SHM_SEG_REPLACED;
        fd = seg_open(name, O_CREAT | O_EXCL);
    }
    if (fd < 0)
        return hb_err_set(e, fd, "%s: cannot create: %s", name, strerror(-fd));
    /* The umask may have narrowed the mode; the check on attach wants 0600 exactly. And
     * the lock at once: whoever opened the new file in between and locked it first is
     * another creator racing us, and wins. */
    int rc = fchmod(fd, 0600) < 0 ? -errno : try_lock(fd);
    if (rc < 0) {
        close(fd);
        return hb_err_set(e, rc == -EWOULDBLOCK ? -EEXIST : rc,
                           "%s: being created by another process at the same time (%s)", name,
                           strerror(-rc));
    }
    int err = posix_fallocate(fd, 0, (off_t)sp->total_size);
    if (err) {
        close(fd);
        shm_unlink(name);
        return hb_err_set(e, -err,
                           "%s: cannot reserve %llu bytes in /dev/shm: %s (check df -h "
                           "/dev/shm)",
                           name, (unsigned long long)sp->total_size, strerror(err));
    }
    void *m = mmap(NULL, sp->total_size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    err = errno;
    if (m == MAP_FAILED) {
        close(fd);
        shm_unlink(name);
        return hb_err_set(e, -err, "%s: mmap: %s", name, strerror(err));
    }
    write_header(m, name, sp);
    atomic_store_explicit(&((struct shm_seg_hdr *)m)->ready, SHM_SEG_READY,
                          memory_order_release);
    s->base = m;
    s->size = sp->total_size;
    snprintf(s->name, sizeof s->name, "%s", name);
    keep_lock(s, fd);
    return result;
}

int shm_seg_check(const struct shm_seg_hdr *h, uint32_t ready, uint64_t file_size,
                  const struct shm_seg_spec *sp, const char *name, struct hb_err *e)
{
    if (h->magic != sp->magic) {
        const char *k = kind_of_magic(h->magic);
        if (k)
            return hb_err_set(e, -EPROTO, "%s: wrong magic: this is a %s segment, not a %s",
                               name, k, sp->kind);
        return hb_err_set(e, -EPROTO,
                           "%s: wrong magic 0x%016llx, expected 0x%016llx (not a hilbench "
                           "%s segment, or corrupt)",
                           name, (unsigned long long)h->magic, (unsigned long long)sp->magic,
                           sp->kind);
    }
    if (ready != SHM_SEG_READY)
        return hb_err_set(e, -EAGAIN, "%s: not initialised yet (creator pid %d)", name,
                           (int)h->creator_pid);
    if (h->version != sp->version)
        return hb_err_set(e, -EPROTO,
                           "%s: wrong layout version %u, expected %u (created by another "
                           "hilbench build?)",
                           name, h->version, sp->version);
    if (sp->slot_size && h->slot_size != sp->slot_size)
        return hb_err_set(e, -EPROTO, "%s: wrong slot size %u bytes, expected %u", name,
                           h->slot_size, sp->slot_size);
    if (sp->capacity && h->capacity != sp->capacity)
        return hb_err_set(e, -EPROTO, "%s: wrong capacity %u, expected %u", name, h->capacity,
                           sp->capacity);
    if (h->hdr_size != sp->hdr_size)
        return hb_err_set(e, -EPROTO, "%s: corrupt header: header size %u, expected %u", name,
                           h->hdr_size, sp->hdr_size);
    if (sp->size_fn && h->total_size != sp->size_fn(h->slot_size, h->capacity))
        return hb_err_set(e, -EPROTO,
                           "%s: corrupt header: total size %llu, but slot size %u and capacity "
                           "%u need %llu",
                           name, (unsigned long long)h->total_size, h->slot_size, h->capacity,
                           (unsigned long long)sp->size_fn(h->slot_size, h->capacity));
    if (h->total_size < sp->hdr_size)
        return hb_err_set(e, -EPROTO, "%s: corrupt header: total size %llu below its header",
                           name, (unsigned long long)h->total_size);
    if (file_size < h->total_size)
        return hb_err_set(e, -EPROTO, "%s: truncated: %llu bytes, its layout needs %llu", name,
                           (unsigned long long)file_size, (unsigned long long)h->total_size);
    return 0;
}

static int attach(struct shm_seg *s, const char *name, const struct shm_seg_spec *sp,
                  bool owned, struct hb_err *e)
{
    memset(s, 0, sizeof *s);
    int fd = seg_open(name, 0);
    if (fd < 0) {
        if (fd == -ENOENT)
            return hb_err_set(e, -ENOENT, "%s: no such %s segment (is the bench running "
                                           "with this --instance?)",
                               name, sp->kind);
        return hb_err_set(e, fd, "%s: cannot open: %s", name, strerror(-fd));
    }
    struct stat st;
    int rc = check_owner(fd, name, &st, e);
    if (rc < 0) {
        close(fd);
        return rc;
    }
    if ((size_t)st.st_size < sizeof(struct shm_seg_hdr)) {
        close(fd);
        return hb_err_set(e, -EPROTO,
                           "%s: truncated: %lld bytes, too small for the %zu-byte header",
                           name, (long long)st.st_size, sizeof(struct shm_seg_hdr));
    }
    struct shm_seg_hdr h;
    void *m = mmap(NULL, sizeof h, PROT_READ, MAP_SHARED, fd, 0);
    if (m == MAP_FAILED) {
        int err = errno;
        close(fd);
        return hb_err_set(e, -err, "%s: mmap: %s", name, strerror(err));
    }
    uint32_t ready = atomic_load_explicit(&((struct shm_seg_hdr *)m)->ready,
                                          memory_order_acquire);
    memcpy(&h, m, sizeof h);
    munmap(m, sizeof h);
    rc = shm_seg_check(&h, ready, (uint64_t)st.st_size, sp, name, e);
    if (rc == 0 && owned && (rc = try_lock(fd)) < 0) {
        int holder = rc == -EWOULDBLOCK ? lockinfo_holder(&st) : 0;
        rc = rc == -EWOULDBLOCK
                 ? hb_err_set(e, -EBUSY, "%s: in use: pid %d holds it (one owner at a time)",
                               name, holder)
                 : hb_err_set(e, rc, "%s: flock: %s", name, strerror(-rc));
    }
    if (rc < 0) {
        close(fd);
        return rc;
    }
    m = mmap(NULL, h.total_size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    int err = errno;
    if (m == MAP_FAILED) {
        close(fd);
        return hb_err_set(e, -err, "%s: mmap: %s", name, strerror(err));
    }
    if (owned) {
        keep_lock(s, fd);
    } else {
        s->has_rec_fd = true; /* kept for the records this attach will hold */
        s->rec_fd = fd;
    }
    s->base = m;
    s->size = h.total_size;
    snprintf(s->name, sizeof s->name, "%s", name);
    return 0;
}

int shm_seg_attach(struct shm_seg *s, const char *name, const struct shm_seg_spec *sp,
                   struct hb_err *e)
{
    return attach(s, name, sp, false, e);
}

int shm_seg_attach_owned(struct shm_seg *s, const char *name, const struct shm_seg_spec *sp,
                         struct hb_err *e)
{
    return attach(s, name, sp, true, e);
}

int shm_seg_holder(const char *name, struct hb_err *e)
{
    int fd = seg_open(name, 0);
    if (fd == -ENOENT)
        return 0;
    if (fd < 0)
        return hb_err_set(e, fd, "%s: cannot open: %s", name, strerror(-fd));
    struct stat st;
    int rc = check_owner(fd, name, &st, e);
    if (rc == 0) {
        rc = try_lock(fd);
        if (rc == -EWOULDBLOCK) {
            rc = lockinfo_holder(&st);
            if (rc <= 0)
                rc = 1; /* held, by a pid /proc/locks does not show */
        } else if (rc < 0)
            rc = hb_err_set(e, rc, "%s: flock: %s", name, strerror(-rc));
    }
    close(fd); /* releases the lock we may have taken */
    return rc;
}

void shm_seg_detach(struct shm_seg *s)
{
    if (s->base)
        munmap(s->base, s->size);
    if (s->locked)
        close(s->lock_fd);
    else if (s->has_rec_fd)
        close(s->rec_fd);
    s->locked = false;
    s->has_rec_fd = false;
    s->base = NULL;
    s->size = 0;
}

int shm_seg_unlink(const char *name)
{
    return shm_unlink(name) < 0 ? -errno : 0;
}
