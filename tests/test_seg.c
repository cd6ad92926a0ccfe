/* Segment headers: attaching to a segment that is not what the caller expects
 * fails with a message naming what is wrong (one case each), and stale segments
 * are reused or replaced, never trusted blindly. A segment planted by another user
 * (run as nobody here), with mode 0666 or behind a symbolic link, is neither reused
 * nor attached; liveness is the creator's lock, not the pid the header claims. */
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <stddef.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "shm/ckpt.h"
#include "shm/clock.h"
#include "shm/ring.h"
#include "tests/check.h"

static char name[64];

/* Runs the shell command cmd as nobody (setpriv, as another local user would). */
static int as_nobody(const char *cmd)
{
    char full[1024];
    snprintf(full, sizeof full,
             "setpriv --reuid=nobody --regid=nogroup --clear-groups sh -c '%s'", cmd);
    return system(full);
}

/* Copies the named segment's bytes to path (a template for a planted one). */
static void copy_segment(const char *path)
{
    char cmd[300];
    snprintf(cmd, sizeof cmd, "cp /dev/shm%s %s && chmod 0644 %s", name, path, path);
    if (system(cmd) != 0)
        fprintf(stderr, "copy failed\n");
}

static void fresh_ring(struct shm_ring *r, uint32_t slot, uint32_t cap)
{
    shm_seg_unlink(name);
    struct hb_err e = {0};
    int rc = shm_ring_create(r, name, &(struct shm_ring_spec){slot, cap}, &e);
    if (rc < 0) {
        fprintf(stderr, "create %s: %s\n", name, e.msg);
        exit(2);
    }
}

/* Patches one header field of the named segment in place. */
static void patch(size_t off, const void *val, size_t len)
{
    int fd = shm_open(name, O_RDWR, 0);
    uint8_t *m = mmap(NULL, 4096, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    memcpy(m + off, val, len);
    munmap(m, 4096);
    close(fd);
}

static int attach_msg(const struct shm_ring_spec *sp, struct hb_err *e)
{
    struct shm_ring r;
    int rc = shm_ring_attach(&r, name, sp, e);
    if (rc == 0)
        shm_ring_close(&r);
    return rc;
}

/* A process that creates a segment and exits: its segment is then stale. */
static void create_in_child(uint32_t slot, uint32_t cap)
{
    pid_t p = fork();
    if (p == 0) {
        struct shm_ring r;
        struct hb_err e;
        _exit(shm_ring_create(&r, name, &(struct shm_ring_spec){slot, cap}, &e) < 0);
    }
    int st;
    waitpid(p, &st, 0);
}

/* A live process that has created the segment and holds it until killed: its pid once
 * the segment exists, or -1. */
static pid_t live_creator(const struct shm_ring_spec *sp)
{
    int pfd[2];
    if (pipe(pfd) != 0)
        return -1;
    pid_t p = fork();
    if (p == 0) {
        struct shm_ring rr;
        struct hb_err ee;
        shm_ring_create(&rr, name, sp, &ee);
        char c = 1;
        if (write(pfd[1], &c, 1) != 1)
            _exit(1);
        pause();
        _exit(0);
    }
    char c;
    bool ready = p > 0 && read(pfd[0], &c, 1) == 1;
    close(pfd[0]);
    close(pfd[1]);
    if (!ready && p > 0) {
        kill(p, SIGKILL);
        waitpid(p, NULL, 0);
    }
    return ready ? p : -1;
}

static void stop_creator(pid_t p)
{
    if (p > 0) {
        kill(p, SIGKILL);
        waitpid(p, NULL, 0);
    }
}

int main(void)
{
    snprintf(name, sizeof name, "/hil.test-seg-%d.ring", (int)getpid());
    struct shm_ring r;
    struct hb_err e;
    const struct shm_ring_spec good = {64, 16};

    CHECK_CASE("attach with the expected layout succeeds") {
        fresh_ring(&r, 64, 16);
        e.msg[0] = 0;
        int rc = attach_msg(&good, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        shm_ring_close(&r);
    }

    CHECK_CASE("wrong magic is refused, naming the magic") {
        fresh_ring(&r, 64, 16);
        shm_ring_close(&r);
        uint64_t bad = 0x1122334455667788ull;
        patch(offsetof(struct shm_seg_hdr, magic), &bad, 8);
        int rc = attach_msg(&good, &e);
        CHECK(rc == -EPROTO, "rc %d", rc);
        CHECK(strstr(e.msg, "wrong magic") && strstr(e.msg, "1122334455667788"), "msg: %s",
              e.msg);
    }

    CHECK_CASE("a segment of another kind is refused, naming its kind") {
        shm_seg_unlink(name);
        struct shm_clock c;
        int rc = shm_clock_create(&c, name, &(struct shm_clock_spec){SHM_CLOCK_LOCKSTEP, 10, 80, 0, 1},
                                  &e);
        CHECK(rc == 0, "create clock: %s", e.msg);
        shm_clock_close(&c);
        rc = attach_msg(&good, &e);
        CHECK(rc == -EPROTO && strstr(e.msg, "clock segment, not a ring"), "rc %d msg: %s", rc,
              e.msg);
    }

    CHECK_CASE("wrong layout version is refused, naming both versions") {
        fresh_ring(&r, 64, 16);
        shm_ring_close(&r);
        uint32_t v = SHM_RING_VERSION + 6;
        patch(offsetof(struct shm_seg_hdr, version), &v, 4);
        int rc = attach_msg(&good, &e);
        CHECK(rc == -EPROTO, "rc %d", rc);
        CHECK(strstr(e.msg, "wrong layout version 7, expected 1"), "msg: %s", e.msg);
    }

    CHECK_CASE("wrong slot size is refused, naming both sizes") {
        fresh_ring(&r, 64, 16);
        shm_ring_close(&r);
        int rc = attach_msg(&(struct shm_ring_spec){72, 16}, &e);
        CHECK(rc == -EPROTO, "rc %d", rc);
        CHECK(strstr(e.msg, "wrong slot size 64 bytes, expected 72"), "msg: %s", e.msg);
    }

    CHECK_CASE("wrong capacity is refused, naming both capacities") {
        fresh_ring(&r, 64, 16);
        shm_ring_close(&r);
        int rc = attach_msg(&(struct shm_ring_spec){64, 32}, &e);
        CHECK(rc == -EPROTO, "rc %d", rc);
        CHECK(strstr(e.msg, "wrong capacity 16, expected 32"), "msg: %s", e.msg);
    }

    CHECK_CASE("a truncated segment is refused, naming its length and the layout's") {
        fresh_ring(&r, 64, 16);
        shm_ring_close(&r);
        int fd = shm_open(name, O_RDWR, 0);
        int t = ftruncate(fd, 1000);
        close(fd);
        CHECK(t == 0, "ftruncate");
        int rc = attach_msg(&good, &e);
        char want[80];
        snprintf(want, sizeof want, "truncated: 1000 bytes, its layout needs %llu",
                 (unsigned long long)shm_ring_size(64, 16));
        CHECK(rc == -EPROTO && strstr(e.msg, want), "rc %d msg: %s", rc, e.msg);
    }

    CHECK_CASE("a segment shorter than a header is refused as truncated") {
        fresh_ring(&r, 64, 16);
        shm_ring_close(&r);
        int fd = shm_open(name, O_RDWR, 0);
        int t = ftruncate(fd, 20);
        close(fd);
        CHECK(t == 0, "ftruncate");
        int rc = attach_msg(&good, &e);
        CHECK(rc == -EPROTO && strstr(e.msg, "truncated: 20 bytes"), "rc %d msg: %s", rc, e.msg);
    }

    CHECK_CASE("a header whose sizes disagree with its total size is corrupt") {
        fresh_ring(&r, 64, 16);
        shm_ring_close(&r);
        uint64_t total = 12345;
        patch(offsetof(struct shm_seg_hdr, total_size), &total, 8);
        int rc = attach_msg(&(struct shm_ring_spec){0, 0}, &e);
        CHECK(rc == -EPROTO && strstr(e.msg, "corrupt header"), "rc %d msg: %s", rc, e.msg);
    }

    CHECK_CASE("a missing segment names itself") {
        shm_seg_unlink(name);
        int rc = attach_msg(&good, &e);
        CHECK(rc == -ENOENT && strstr(e.msg, name), "rc %d msg: %s", rc, e.msg);
    }

    CHECK_CASE("a stale segment of the same layout is reused and reset") {
        shm_seg_unlink(name);
        create_in_child(64, 16);
        int rc = shm_ring_create(&r, name, &good, &e);
        CHECK(rc == SHM_SEG_REUSED, "rc %d", rc);
        CHECK(strstr(e.msg, "reusing a stale segment"), "msg: %s", e.msg);
        CHECK(shm_seg_hdr(&r.seg)->creator_pid == getpid(), "creator is us now");
        CHECK(shm_ring_head(&r) == 0, "reset");
        shm_ring_close(&r);
    }

    CHECK_CASE("a stale segment of another layout is replaced, saying why") {
        shm_seg_unlink(name);
        create_in_child(128, 16);
        int rc = shm_ring_create(&r, name, &good, &e);
        CHECK(rc == SHM_SEG_REPLACED, "rc %d", rc);
        CHECK(strstr(e.msg, "replacing a stale segment") && strstr(e.msg, "slot size 128"),
              "msg: %s", e.msg);
        shm_ring_close(&r);
    }

    CHECK_CASE("a segment whose creator is alive is not taken over") {
        shm_seg_unlink(name);
        pid_t p = live_creator(&good);
        CHECK(p > 0, "child ready");
        int rc = shm_ring_create(&r, name, &good, &e);
        CHECK(rc == -EEXIST && strstr(e.msg, "in use"), "rc %d msg: %s", rc, e.msg);
        stop_creator(p);
    }

    char tmpl[96];
    snprintf(tmpl, sizeof tmpl, "/tmp/hil-test-seg-%d.copy", (int)getpid());
    CHECK_CASE("a valid-looking segment planted by nobody with mode 0666 is neither reused nor "
               "attached; the message names owner, mode and the way out")
    {
        shm_seg_unlink(name);
        create_in_child(64, 16); /* a stale segment of exactly the right layout */
        copy_segment(tmpl);
        shm_seg_unlink(name);
        char cmd[300];
        snprintf(cmd, sizeof cmd, "umask 0; cat %s > /dev/shm%s", tmpl, name);
        CHECK(as_nobody(cmd) == 0, "nobody could not plant %s", name);
        int rc = shm_ring_create(&r, name, &good, &e);
        CHECK(rc == -EPERM && strstr(e.msg, "nobody") && strstr(e.msg, "0666") &&
                  strstr(e.msg, "rm /dev/shm"),
              "create: rc %d: %s", rc, e.msg);
        e.msg[0] = 0;
        rc = attach_msg(&good, &e);
        CHECK(rc == -EPERM && strstr(e.msg, "nobody"), "attach: rc %d: %s", rc, e.msg);
        shm_seg_unlink(name);
    }
    CHECK_CASE("our own segment with mode 0644 is refused too")
    {
        shm_seg_unlink(name);
        create_in_child(64, 16);
        char path[128];
        snprintf(path, sizeof path, "/dev/shm%s", name);
        CHECK(chmod(path, 0644) == 0, "chmod");
        int rc = shm_ring_create(&r, name, &good, &e);
        CHECK(rc == -EPERM && strstr(e.msg, "0644"), "create: rc %d: %s", rc, e.msg);
        rc = attach_msg(&good, &e);
        CHECK(rc == -EPERM && strstr(e.msg, "0644"), "attach: rc %d: %s", rc, e.msg);
        shm_seg_unlink(name);
    }
    CHECK_CASE("a symbolic link under a segment's name is not followed")
    {
        shm_seg_unlink(name);
        create_in_child(64, 16);
        copy_segment(tmpl);
        shm_seg_unlink(name);
        CHECK(chmod(tmpl, 0600) == 0, "chmod");
        char path[128];
        snprintf(path, sizeof path, "/dev/shm%s", name);
        CHECK(symlink(tmpl, path) == 0, "symlink");
        int rc = shm_ring_create(&r, name, &good, &e);
        CHECK(rc < 0 && strstr(e.msg, name), "create through a link: rc %d: %s", rc, e.msg);
        rc = attach_msg(&good, &e);
        CHECK(rc < 0, "attach through a link: rc %d: %s", rc, e.msg);
        struct stat st;
        CHECK(lstat(path, &st) == 0 && S_ISLNK(st.st_mode),
              "the link is still there, untouched");
        unlink(path);
    }
    CHECK_CASE("a forged creator_pid of 1 (alive) does not keep a stale segment: only a held "
               "lock does")
    {
        shm_seg_unlink(name);
        create_in_child(64, 16);
        int32_t one = 1;
        patch(offsetof(struct shm_seg_hdr, creator_pid), &one, sizeof one);
        int rc = shm_ring_create(&r, name, &good, &e);
        CHECK(rc == SHM_SEG_REUSED && strstr(e.msg, "pid 1"), "rc %d: %s", rc, e.msg);
        if (rc >= 0)
            shm_ring_close(&r);
    }
    CHECK_CASE("a live creator is named by the kernel's pid, even when its header lies")
    {
        shm_seg_unlink(name);
        pid_t p = live_creator(&good);
        CHECK(p > 0, "child ready");
        int32_t dead = 999999;
        patch(offsetof(struct shm_seg_hdr, creator_pid), &dead, sizeof dead);
        int rc = shm_ring_create(&r, name, &good, &e);
        char want[32];
        snprintf(want, sizeof want, "pid %d holds it", (int)p);
        CHECK(rc == -EEXIST && strstr(e.msg, want), "rc %d msg: %s", rc, e.msg);
        stop_creator(p);
        rc = shm_ring_create(&r, name, &good, &e);
        CHECK(rc == SHM_SEG_REUSED, "after it died: rc %d: %s", rc, e.msg);
        if (rc >= 0)
            shm_ring_close(&r);
    }
    CHECK_CASE("a checkpoint has one owner at a time")
    {
        char ck[64];
        snprintf(ck, sizeof ck, "/hil.test-seg-%d.ckpt.x", (int)getpid());
        shm_seg_unlink(ck);
        int pfd[2];
        CHECK(pipe(pfd) == 0, "pipe");
        pid_t p = fork();
        if (p == 0) {
            struct shm_ckpt k;
            struct hb_err ee;
            int rc = shm_ckpt_open(&k, ck, 64, 7, &ee);
            char c = rc >= 0;
            if (write(pfd[1], &c, 1) != 1)
                _exit(1);
            pause();
            _exit(0);
        }
        char c = 0;
        CHECK(read(pfd[0], &c, 1) == 1 && c == 1, "child opened its checkpoint");
        struct shm_ckpt k;
        int rc = shm_ckpt_open(&k, ck, 64, 7, &e);
        char want[32];
        snprintf(want, sizeof want, "pid %d", (int)p);
        CHECK(rc == -EBUSY && strstr(e.msg, want), "second owner: rc %d: %s", rc, e.msg);
        kill(p, SIGKILL);
        waitpid(p, NULL, 0);
        rc = shm_ckpt_open(&k, ck, 64, 7, &e);
        CHECK(rc == 1, "after the owner died, its checkpoint opens again: rc %d: %s", rc,
              e.msg);
        if (rc >= 0)
            shm_ckpt_close(&k);
        shm_seg_unlink(ck);
        close(pfd[0]);
        close(pfd[1]);
    }
    unlink(tmpl);

    CHECK_CASE("a segment larger than /dev/shm can hold fails at creation, not later") {
        shm_seg_unlink(name);
        /* 2^40 bytes of slots: posix_fallocate must refuse it up front. */
        int rc = shm_ring_create(&r, name, &(struct shm_ring_spec){1u << 20, 1u << 20}, &e);
        CHECK(rc == -ENOSPC || rc == -EFBIG, "rc %d msg: %s", rc, e.msg);
        CHECK(strstr(e.msg, "cannot reserve"), "msg: %s", e.msg);
        struct shm_ring r2;
        CHECK(shm_ring_attach(&r2, name, &good, &e) == -ENOENT, "nothing left behind");
    }

    CHECK_CASE("bad ring parameters are refused") {
        shm_seg_unlink(name);
        CHECK(shm_ring_create(&r, name, &(struct shm_ring_spec){64, 12}, &e) == -EINVAL &&
                  strstr(e.msg, "power of two"),
              "cap 12: %s", e.msg);
        CHECK(shm_ring_create(&r, name, &(struct shm_ring_spec){60, 16}, &e) == -EINVAL &&
                  strstr(e.msg, "multiple of 8"),
              "slot 60: %s", e.msg);
    }

    CHECK_CASE("instance names are checked") {
        char out[SHM_NAME_MAX];
        CHECK(shm_name(out, sizeof out, "bench1", "cmd", &e) == 0 &&
                  !strcmp(out, "/hil.bench1.cmd"),
              "%s", out);
        CHECK(shm_name(out, sizeof out, "a/b", "cmd", &e) == -EINVAL, "slash");
        CHECK(shm_name(out, sizeof out, "", "cmd", &e) == -EINVAL, "empty");
        CHECK(shm_name(out, sizeof out, "a.b", "cmd", &e) == -EINVAL, "dot");
    }

    shm_seg_unlink(name);
    return check_done();
}
