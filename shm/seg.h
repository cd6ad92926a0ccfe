/* seg: POSIX shared-memory segments that describe themselves.
 *
 * Every segment of a bench (rings, the clock, checkpoints) is a file in /dev/shm
 * named /hil.<instance>.<what>, starting with a struct shm_seg_hdr: a magic that
 * says what kind of segment it is, a layout version, the sizes that define the
 * layout, and the pid of its creator. Shared memory is a file format: fixed-width
 * fields, no pointers (each process maps it at another address), sizes checked on
 * every attach, so a mismatched or corrupt segment is refused with a message and
 * never trusted blindly.
 *
 * Lifecycle: one process (the supervisor, or a daemon for its own checkpoint)
 * creates a segment; any number attach; the creator, or whoever tears the bench
 * down, unlinks it. Creation reserves the memory with posix_fallocate, so a full
 * /dev/shm is an error at creation instead of a SIGBUS on first touch. The header
 * is written before `ready` is set (release), attachers check `ready` (acquire).
 *
 * Trust: /dev/shm is writable by every user, so a segment is used only when it is a
 * regular file owned by this user with mode 0600 (checked with fstat on the open
 * descriptor, opened with O_NOFOLLOW so a symbolic link cannot redirect it); anything
 * else is refused with a message naming the owner, the mode and the way out. "This
 * user" is the file-system uid (shm_seg_uid), the one the kernel checks the open
 * against: the effective uid everywhere but inside a setuid program that keeps root
 * and sets the file-system uid to its caller's, as LinuxCNC's rtapi_app does (getuid
 * and geteuid are 0 there), which is where the bench's HAL component runs.
 *
 * Liveness: the creator holds an exclusive flock(2) on the segment for as long as it
 * has it mapped (released when it detaches or dies, however it dies), and so does the
 * owner of a checkpoint that attaches it (shm_seg_attach_owned). A segment whose lock
 * nobody holds is stale; the creator_pid in the header is only reported, never
 * trusted: another process could have written any number there. The pid in messages
 * about a live holder is the kernel's (/proc/locks).
 *
 *     struct shm_seg s;
 *     struct shm_seg_spec sp = { .magic = MY_MAGIC, .version = 1, .kind = "ring",
 *                                .slot_size = 64, .capacity = 1024, .total_size = n };
 *     rc = shm_seg_create(&s, "/hil.x.cmd", &sp, &e);   // 0, SHM_SEG_REUSED, SHM_SEG_REPLACED
 *     ... s.base ...
 *     shm_seg_detach(&s); shm_seg_unlink("/hil.x.cmd");
 */
#ifndef HIL_SHM_SEG_H
#define HIL_SHM_SEG_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>

#include "common/err.h"

#define SHM_CACHELINE 64
#define SHM_NAME_MAX 96

/* The first 128 bytes of every segment. */
struct shm_seg_hdr {
    uint64_t magic;        /* kind of segment, SHM_MAGIC_* */
    uint32_t version;      /* layout version of that kind */
    uint32_t hdr_size;     /* bytes of the kind's header, before its data area */
    uint64_t total_size;   /* bytes of the whole segment */
    uint32_t slot_size;    /* ring: payload bytes per slot; ckpt: state bytes */
    uint32_t capacity;     /* ring: slots (a power of two); clock: participant slots */
    int32_t creator_pid;   /* who created it (stale detection) */
    _Atomic uint32_t ready; /* SHM_SEG_READY once the creator has initialised it */
    uint64_t created_ns;   /* CLOCK_REALTIME at creation: identifies one incarnation */
    char name[64];         /* the name it was created under (diagnostics) */
    uint8_t pad_[16];
};
_Static_assert(sizeof(struct shm_seg_hdr) == 128, "segment header is 128 bytes");

#define SHM_SEG_READY 0x52454459u /* "REDY" */

#define SHM_MAGIC8(a, b, c, d, e, f, g, h)                                                     \
    ((uint64_t)(a) | (uint64_t)(b) << 8 | (uint64_t)(c) << 16 | (uint64_t)(d) << 24 |          \
     (uint64_t)(e) << 32 | (uint64_t)(f) << 40 | (uint64_t)(g) << 48 | (uint64_t)(h) << 56)
#define SHM_MAGIC_RING SHM_MAGIC8('H', 'I', 'L', 'R', 'I', 'N', 'G', '1')
#define SHM_MAGIC_CLOCK SHM_MAGIC8('H', 'I', 'L', 'C', 'L', 'O', 'C', 'K')
#define SHM_MAGIC_CKPT SHM_MAGIC8('H', 'I', 'L', 'C', 'K', 'P', 'T', '1')

struct shm_seg_spec {
    uint64_t magic;
    uint32_t version;
    const char *kind;     /* "ring", "clock", "ckpt": for messages */
    uint32_t hdr_size;
    uint32_t slot_size;   /* on attach: 0 accepts any */
    uint32_t capacity;    /* on attach: 0 accepts any */
    uint64_t total_size;  /* on create: the size; on attach: computed from the header
                             by the kind (see size_fn) */
    /* On attach: the size a header with these slot_size/capacity must have, so a
     * corrupt header is told from a truncated file. NULL: trust hdr->total_size. */
    uint64_t (*size_fn)(uint32_t slot_size, uint32_t capacity);
};

struct shm_seg {
    void *base;
    size_t size;
    char name[SHM_NAME_MAX];
    bool locked; /* lock_fd holds the segment's flock (creator, or owner) */
    int lock_fd;
    bool has_rec_fd; /* rec_fd: this attach's own open file, for shm_seg_hold */
    int rec_fd;
};

/* Records in a segment (a ring's producer and consumers, the clock's participants)
 * are held the way a segment is by its creator: by a lock the kernel drops when the
 * holder dies, however it dies, never by a pid in the record that may have been reused
 * or forged. The lock is an open file description lock (F_OFD_SETLK) on the record's
 * bytes, taken through this attach's own descriptor, so two attaches in one process
 * are two holders, and a fork does not carry it into an exec'd child (O_CLOEXEC).
 * hold: 0, or -EBUSY when another holds it. held: 1 when another attach (of any
 * process) holds a byte of it, 0 when none does, or negative errno. A holder's own
 * attach sees its own lock as free. */
int shm_seg_hold(struct shm_seg *s, uint64_t off, uint64_t len);
int shm_seg_held(const struct shm_seg *s, uint64_t off, uint64_t len);
void shm_seg_unhold(struct shm_seg *s, uint64_t off, uint64_t len);

/* Positive results of shm_seg_create, with a message in e saying what was found. */
#define SHM_SEG_REUSED 1   /* a stale segment (dead creator) of the same layout, reset */
#define SHM_SEG_REPLACED 2 /* a stale segment of another layout, unlinked and recreated */

/* Builds "/hil.<instance>.<what>". Returns 0, or -EINVAL (instance empty, too long,
 * or containing '/' or whitespace). */
int shm_name(char *out, size_t outlen, const char *instance, const char *what,
             struct hb_err *e);

/* Creates and maps name with spec->total_size bytes, mode 0600, zero-filled, header
 * written, ready set, and takes its lock. A segment of that name whose lock nobody
 * holds (its creator is gone) is reused (same layout, re-initialised) or replaced
 * (other layout or corrupt); one whose lock is held is -EEXIST (the message names the
 * holder's pid); one that is not this user's 0600 regular file is -EPERM (the message
 * names owner and mode, and how to remove it). Returns 0, SHM_SEG_REUSED,
 * SHM_SEG_REPLACED, or negative errno (-ENOSPC when /dev/shm is full). */
int shm_seg_create(struct shm_seg *s, const char *name, const struct shm_seg_spec *spec,
                   struct hb_err *e);

/* Maps an existing segment after checking its owner and mode (as shm_seg_create) and
 * its header against spec (shm_seg_check). Returns 0, -ENOENT (no such segment),
 * -EPERM (not this user's 0600 regular file), -EAGAIN (creator still initialising),
 * or -EPROTO (wrong magic, version, slot size, capacity, corrupt or truncated; the
 * message names which and the values found and expected). */
int shm_seg_attach(struct shm_seg *s, const char *name, const struct shm_seg_spec *spec,
                   struct hb_err *e);

/* As shm_seg_attach, and takes the segment's lock as its one owner (a daemon's own
 * checkpoint, attached again after a restart). -EBUSY when another live process holds
 * it (the message names its pid). */
int shm_seg_attach_owned(struct shm_seg *s, const char *name, const struct shm_seg_spec *spec,
                         struct hb_err *e);

/* The header check of shm_seg_attach, on a copy of the first 128 bytes (h), the value
 * of its ready word as loaded (acquire) and the file's length: 0 when h describes a
 * segment of spec's kind whose layout fits in file_size bytes, else -EAGAIN (not
 * ready) or -EPROTO with a message naming the field. name is for messages. Pure. */
int shm_seg_check(const struct shm_seg_hdr *h, uint32_t ready, uint64_t file_size,
                  const struct shm_seg_spec *spec, const char *name, struct hb_err *e);

/* Whether another process holds the lock of segment name: its pid (> 0), 0 (nobody:
 * stale, or no such segment), or negative errno (-EPERM: not this user's 0600 file,
 * with a message). For finding the daemons of a dead bench. */
int shm_seg_holder(const char *name, struct hb_err *e);

/* The header of a mapped segment. */
static inline struct shm_seg_hdr *shm_seg_hdr(const struct shm_seg *s)
{
    return (struct shm_seg_hdr *)s->base;
}

void shm_seg_detach(struct shm_seg *s);

/* Removes the name (mappings stay valid). Returns 0 or negative errno. */
int shm_seg_unlink(const char *name);

/* Whether process pid exists and is not a zombie. */
int shm_pid_alive(int32_t pid);

/* The uid whose segments this process uses and creates: its file-system uid. */
uid_t shm_seg_uid(void);

#endif
