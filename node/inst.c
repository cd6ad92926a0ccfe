#include "node/inst.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static int remove_matching(const char *instance, const char *what);

/* The checkpoints and scratch areas of the instance that a live process holds (a
 * daemon whose supervisor died): "plantd (pid 123), ..." into names and " 123 ..." into
 * pids. Returns how many, or negative errno (a segment that is not ours). */
static int find_holders(const char *instance, char *names, size_t nlen, char *pids, size_t plen,
                        struct hb_err *e)
{
    char prefix[128];
    snprintf(prefix, sizeof prefix, "hil.%s.", instance);
    size_t pl = strlen(prefix);
    DIR *d = opendir("/dev/shm");
    if (!d)
        return 0;
    int n = 0, rc = 0, seen[32];
    struct dirent *de;
    while ((de = readdir(d))) {
        const char *what = de->d_name + pl;
        if (strncmp(de->d_name, prefix, pl) ||
            (strncmp(what, "ckpt.", 5) && strncmp(what, "scratch.", 8)))
            continue;
        char nm[300];
        snprintf(nm, sizeof nm, "/%s", de->d_name);
        int pid = shm_seg_holder(nm, e);
        if (pid < 0) {
            rc = pid;
            break;
        }
        if (pid == 0)
            continue;
        /* "ckpt.plantd" -> plantd; "scratch.faultd.line" -> faultd */
        const char *who = strchr(what, '.') + 1;
        size_t wl = strcspn(who, ".");
        bool dup = false; /* faultd holds two scratch areas and its checkpoint */
        for (int i = 0; i < n && !dup; i++)
            dup = seen[i] == pid;
        if (dup || n == 32)
            continue;
        seen[n] = pid;
        size_t o = strlen(names), p = strlen(pids);
        snprintf(names + o, nlen - o, "%s%.*s (pid %d)", n ? ", " : "", (int)wl, who, pid);
        snprintf(pids + p, plen - p, " %d", pid);
        n++;
    }
    closedir(d);
    return rc < 0 ? rc : n;
}

static void tell(const struct inst_spec *sp, int rc, const struct hb_err *e)
{
    if (rc > 0 && sp->notice)
        sp->notice(sp->notice_arg, e->msg);
}

int inst_create(const struct inst_spec *sp, struct inst *in, struct hb_err *e)
{
    memset(in, 0, sizeof *in);
    snprintf(in->instance, sizeof in->instance, "%s", sp->instance);
    char nm[SHM_NAME_MAX];
    int rc = shm_name(nm, sizeof nm, sp->instance, "clock", e);
    if (rc < 0)
        return rc;
    /* Another bench of this name? Running: its supervisor holds the clock's lock
     * (shm/seg.h), whatever pid the header claims: refuse, touching nothing. A clock
     * that is not ours (another user's, a planted one) is refused too. */
    int holder = shm_seg_holder(nm, e);
    if (holder < 0)
        return hb_err_prefix(e, holder, "bench instance '%s'", sp->instance);
    if (holder > 0)
        return hb_err_set(
            e, -EEXIST,
            "bench instance '%s' is running (pid %d holds its clock); stop it or "
            "choose another --instance",
            sp->instance, holder);
    struct shm_clock old;
    struct hb_err ignored;
    if (shm_clock_attach(&old, nm, &ignored) == 0) {
        int32_t pid = shm_seg_hdr(&old.seg)->creator_pid;
        shm_clock_close(&old);
        if (sp->notice) {
            char msg[200];
            snprintf(msg, sizeof msg,
                     "bench instance '%s' was left by pid %d, which is not running (nobody "
                     "holds its clock): cleaning up after it",
                     sp->instance, (int)pid);
            sp->notice(sp->notice_arg, msg);
        }
    }
    /* Daemons that outlived a dead supervisor hold their checkpoints' locks: a new
     * bench would reset the rings under them. Refuse and name them. */
    char orphans[600] = "", pids[200] = "";
    int norphans = find_holders(sp->instance, orphans, sizeof orphans, pids, sizeof pids, e);
    if (norphans < 0)
        return norphans;
    if (norphans > 0)
        return hb_err_set(e, -EBUSY,
                           "bench instance '%s': %d daemon%s of an earlier bench %s still "
                           "running (%s); stop %s (kill%s) and run again",
                           sp->instance, norphans, norphans > 1 ? "s" : "",
                           norphans > 1 ? "are" : "is", orphans, norphans > 1 ? "them" : "it",
                           pids);
    /* A crashed bench's checkpoints go (they carry its run id and would be ignored
     * anyway); its clock and rings are reused or replaced below, with a notice each. */
    remove_matching(sp->instance, "ckpt.");
    remove_matching(sp->instance, "scratch.");
    struct shm_clock_spec cs = {sp->mode, sp->frame_hz, sp->plant_hz, sp->end_tick,
                                sp->horizon};
    rc = shm_clock_create(&in->clock, nm, &cs, e);
    tell(sp, rc, e);
    if (rc < 0)
        return rc;
    if (sp->topo)
        in->topo = *sp->topo;
    else
        topo_init(&in->topo, 1, NULL);
    for (int i = 0; i < in->topo.nr; i++) {
        const struct topo_perf_ring *br = &in->topo.r[i];
        const struct topo_ring *t = br->t;
        rc = shm_name(nm, sizeof nm, sp->instance, br->name, e);
        if (rc < 0)
            goto fail;
        struct shm_ring *r = &in->rings[in->nrings];
        rc = shm_ring_create(r, nm, &(struct shm_ring_spec){(uint32_t)topo_slot_size(t->kind),
                                                             t->capacity},
                             e);
        tell(sp, rc, e);
        if (rc < 0)
            goto fail;
        in->nrings++;
        const char *ctl = sp->controller ? sp->controller : topo_controllers[0];
        for (int j = 0; j < br->nreaders; j++) {
            /* The other controllers are not here: reserved, they would hold the ring. */
            if (topo_is_controller(br->readers[j]) && strcmp(br->readers[j], ctl))
                continue;
            rc = shm_ring_consumer_reserve(r, br->readers[j], SHM_RING_READER, e);
            if (rc < 0)
                goto fail;
        }
        if (sp->with_logd && t->logged) {
            enum shm_ring_role role =
                sp->mode == SHM_CLOCK_LOCKSTEP ? SHM_RING_READER : SHM_RING_TAP;
            rc = shm_ring_consumer_reserve(r, "logd", role, e);
            if (rc < 0)
                goto fail;
        }
    }
    for (int i = 0; sp->participants && sp->participants[i]; i++) {
        rc = shm_clock_reserve(&in->clock, sp->participants[i], e);
        if (rc < 0)
            goto fail;
    }
    return 0;
fail:
    inst_close(in);
    inst_destroy(sp->instance);
    return rc;
}

struct shm_ring *inst_ring(struct inst *in, const char *name)
{
    for (int i = 0; i < in->nrings; i++)
        if (!strcmp(in->topo.r[i].name, name))
            return &in->rings[i];
    return NULL;
}

void inst_close(struct inst *in)
{
    for (int i = 0; i < in->nrings; i++)
        shm_ring_close(&in->rings[i]);
    in->nrings = 0;
    if (in->clock.h)
        shm_clock_close(&in->clock);
}

int inst_destroy(const char *instance)
{
    return remove_matching(instance, "");
}

static int remove_matching(const char *instance, const char *what)
{
    char prefix[128];
    snprintf(prefix, sizeof prefix, "hil.%s.%s", instance, what);
    size_t plen = strlen(prefix);
    DIR *d = opendir("/dev/shm");
    if (!d)
        return 0;
    int n = 0;
    struct dirent *de;
    while ((de = readdir(d))) {
        if (strncmp(de->d_name, prefix, plen))
            continue;
        /* Only our own: a file another user planted under the name is not ours to
         * remove (root could; it would hide what happened). */
        struct stat st;
        if (fstatat(dirfd(d), de->d_name, &st, AT_SYMLINK_NOFOLLOW) < 0 ||
            st.st_uid != shm_seg_uid())
            continue;
        char nm[300];
        snprintf(nm, sizeof nm, "/%s", de->d_name);
        if (shm_seg_unlink(nm) == 0)
            n++;
    }
    closedir(d);
    return n;
}
