#include "shm/seg.h"

#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

int shm_name(char *out, size_t outlen, const char *instance, const char *what,
             struct hil_err *e)
{
    if (!instance[0])
        return hil_err_set(e, -EINVAL, "instance name is empty");
    /* No '.': it separates the instance from the segment's own name, and an
     * instance "a" must not own the segments of an instance "a.b". */
    for (const char *p = instance; *p; p++)
        if (!isalnum((unsigned char)*p) && *p != '-' && *p != '_')
            return hil_err_set(e, -EINVAL,
                               "instance name '%s': use only letters, digits, '-' and '_'",
                               instance);
    int n = snprintf(out, outlen, "/hil.%s.%s", instance, what);
    if (n < 0 || (size_t)n >= outlen || (size_t)n >= SHM_NAME_MAX)
        return hil_err_set(e, -EINVAL, "segment name /hil.%s.%s is too long (at most %d)",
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

int shm_seg_create(struct shm_seg *s, const char *name, const struct shm_seg_spec *sp,
                   struct hil_err *e)
{
    memset(s, 0, sizeof *s);
    if (strlen(name) >= SHM_NAME_MAX)
        return hil_err_set(e, -EINVAL, "segment name %s too long", name);
    if (sp->total_size < sizeof(struct shm_seg_hdr) || sp->hdr_size < sizeof(struct shm_seg_hdr))
        return hil_err_set(e, -EINVAL, "%s: layout smaller than its header", name);

    int result = 0;
    int fd = shm_open(name, O_RDWR | O_CREAT | O_EXCL, 0600);
    if (fd < 0 && errno == EEXIST) {
        fd = shm_open(name, O_RDWR, 0600);
        if (fd < 0)
            return hil_err_set(e, -errno, "%s: exists but cannot be opened: %s", name,
                               strerror(errno));
        struct stat st;
        if (fstat(fd, &st) < 0) {
            int err = errno;
            close(fd);
            return hil_err_set(e, -err, "%s: fstat: %s", name, strerror(err));
        }
        struct shm_seg_hdr old = {0};
        if ((size_t)st.st_size >= sizeof old) {
            void *m = mmap(NULL, sizeof old, PROT_READ, MAP_SHARED, fd, 0);
            if (m != MAP_FAILED) {
                memcpy(&old, m, sizeof old);
                munmap(m, sizeof old);
            }
        }
        if (old.creator_pid > 0 && old.creator_pid != getpid() &&
            shm_pid_alive(old.creator_pid)) {
            close(fd);
            return hil_err_set(e, -EEXIST,
                               "%s is in use: created by pid %d, which is still running "
                               "(another bench with the same instance name? use --instance)",
                               name, (int)old.creator_pid);
        }
        char why[160];
        const char *diff = old.ready == SHM_SEG_READY
                               ? layout_diff(&old, st.st_size, sp, why, sizeof why)
                               : "it was never completely initialised";
        if (!diff) {
            /* Same layout: reset it in place. */
            void *m = mmap(NULL, sp->total_size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
            close(fd);
            if (m == MAP_FAILED)
                return hil_err_set(e, -errno, "%s: mmap: %s", name, strerror(errno));
            atomic_store_explicit(&((struct shm_seg_hdr *)m)->ready, 0, memory_order_relaxed);
            memset(m, 0, sp->total_size);
            write_header(m, name, sp);
            atomic_store_explicit(&((struct shm_seg_hdr *)m)->ready, SHM_SEG_READY,
                                  memory_order_release);
            s->base = m;
            s->size = sp->total_size;
            snprintf(s->name, sizeof s->name, "%s", name);
            hil_err_set(e, SHM_SEG_REUSED,
                        "%s: reusing a stale segment left by pid %d (no longer running), "
                        "same layout; its contents were reset",
                        name, (int)old.creator_pid);
            return SHM_SEG_REUSED;
        }
        close(fd);
        shm_unlink(name);
        hil_err_set(e, SHM_SEG_REPLACED,
                    "%s: replacing a stale segment left by pid %d (no longer running): %s",
                    name, (int)old.creator_pid, diff);
        result = SHM_SEG_REPLACED;
        fd = shm_open(name, O_RDWR | O_CREAT | O_EXCL, 0600);
    }
    if (fd < 0)
        return hil_err_set(e, -errno, "%s: shm_open: %s", name, strerror(errno));

    int err = posix_fallocate(fd, 0, (off_t)sp->total_size);
    if (err) {
        close(fd);
        shm_unlink(name);
        return hil_err_set(e, -err,
                           "%s: cannot reserve %llu bytes in /dev/shm: %s (check df -h "
                           "/dev/shm)",
                           name, (unsigned long long)sp->total_size, strerror(err));
    }
    void *m = mmap(NULL, sp->total_size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    err = errno;
    close(fd);
    if (m == MAP_FAILED) {
        shm_unlink(name);
        return hil_err_set(e, -err, "%s: mmap: %s", name, strerror(err));
    }
    write_header(m, name, sp);
    atomic_store_explicit(&((struct shm_seg_hdr *)m)->ready, SHM_SEG_READY,
                          memory_order_release);
    s->base = m;
    s->size = sp->total_size;
    snprintf(s->name, sizeof s->name, "%s", name);
    return result;
}

int shm_seg_attach(struct shm_seg *s, const char *name, const struct shm_seg_spec *sp,
                   struct hil_err *e)
{
    memset(s, 0, sizeof *s);
    int fd = shm_open(name, O_RDWR, 0600);
    if (fd < 0) {
        int err = errno;
        if (err == ENOENT)
            return hil_err_set(e, -ENOENT, "%s: no such %s segment (is the bench running "
                                           "with this --instance?)",
                               name, sp->kind);
        return hil_err_set(e, -err, "%s: shm_open: %s", name, strerror(err));
    }
    struct stat st;
    if (fstat(fd, &st) < 0) {
        int err = errno;
        close(fd);
        return hil_err_set(e, -err, "%s: fstat: %s", name, strerror(err));
    }
    if ((size_t)st.st_size < sizeof(struct shm_seg_hdr)) {
        close(fd);
        return hil_err_set(e, -EPROTO,
                           "%s: truncated: %lld bytes, too small for the %zu-byte header",
                           name, (long long)st.st_size, sizeof(struct shm_seg_hdr));
    }
    struct shm_seg_hdr h;
    void *m = mmap(NULL, sizeof h, PROT_READ, MAP_SHARED, fd, 0);
    if (m == MAP_FAILED) {
        int err = errno;
        close(fd);
        return hil_err_set(e, -err, "%s: mmap: %s", name, strerror(err));
    }
    uint32_t ready = atomic_load_explicit(&((struct shm_seg_hdr *)m)->ready,
                                          memory_order_acquire);
    memcpy(&h, m, sizeof h);
    munmap(m, sizeof h);

    int rc = 0;
    if (h.magic != sp->magic) {
        const char *k = kind_of_magic(h.magic);
        if (k)
            rc = hil_err_set(e, -EPROTO, "%s: wrong magic: this is a %s segment, not a %s",
                             name, k, sp->kind);
        else
            rc = hil_err_set(e, -EPROTO,
                             "%s: wrong magic 0x%016llx, expected 0x%016llx (not a hilbench "
                             "%s segment, or corrupt)",
                             name, (unsigned long long)h.magic, (unsigned long long)sp->magic,
                             sp->kind);
    } else if (ready != SHM_SEG_READY) {
        rc = hil_err_set(e, -EAGAIN, "%s: not initialised yet (creator pid %d)", name,
                         (int)h.creator_pid);
    } else if (h.version != sp->version) {
        rc = hil_err_set(e, -EPROTO,
                         "%s: wrong layout version %u, expected %u (created by another "
                         "hilbench build?)",
                         name, h.version, sp->version);
    } else if (sp->slot_size && h.slot_size != sp->slot_size) {
        rc = hil_err_set(e, -EPROTO, "%s: wrong slot size %u bytes, expected %u", name,
                         h.slot_size, sp->slot_size);
    } else if (sp->capacity && h.capacity != sp->capacity) {
        rc = hil_err_set(e, -EPROTO, "%s: wrong capacity %u, expected %u", name, h.capacity,
                         sp->capacity);
    } else if (sp->size_fn && h.total_size != sp->size_fn(h.slot_size, h.capacity)) {
        rc = hil_err_set(e, -EPROTO,
                         "%s: corrupt header: total size %llu, but slot size %u and capacity "
                         "%u need %llu",
                         name, (unsigned long long)h.total_size, h.slot_size, h.capacity,
                         (unsigned long long)sp->size_fn(h.slot_size, h.capacity));
    } else if ((uint64_t)st.st_size < h.total_size) {
        rc = hil_err_set(e, -EPROTO, "%s: truncated: %lld bytes, its layout needs %llu", name,
                         (long long)st.st_size, (unsigned long long)h.total_size);
    }
    if (rc < 0) {
        close(fd);
        return rc;
    }
    m = mmap(NULL, h.total_size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    int err = errno;
    close(fd);
    if (m == MAP_FAILED)
        return hil_err_set(e, -err, "%s: mmap: %s", name, strerror(err));
    s->base = m;
    s->size = h.total_size;
    snprintf(s->name, sizeof s->name, "%s", name);
    return 0;
}

void shm_seg_detach(struct shm_seg *s)
{
    if (s->base)
        munmap(s->base, s->size);
    s->base = NULL;
    s->size = 0;
}

int shm_seg_unlink(const char *name)
{
    return shm_unlink(name) < 0 ? -errno : 0;
}
