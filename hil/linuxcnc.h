/* linuxcnc: LinuxCNC as the controller of a run ([controller] kind = linuxcnc;
 * docs/linuxcnc.md).
 *
 * LinuxCNC runs whole and unmodified: its own linuxcnc script starts rtapi_app (HAL
 * and the servo thread), milltask (interpreter, task, planner) and io, headless, on a
 * copy of the scenario's machine configuration in <run>/linuxcnc/. Its HAL file loads
 * the bench's HAL component (linuxcnc/hilbench.c), which joins the bench's clock as
 * the controller participant "linuxcnc" in ctrld's place. hil-display, the front end
 * the configuration names, homes the machine, runs the program and ends the run.
 *
 * hil run calls, in this order (each returns 0 or -1 after printing why):
 *   lcnc_check     LinuxCNC installed; this checkout's HAL component built, and the one
 *                  LinuxCNC loads is this build (as root, installed there when it is
 *                  not: make install-linuxcnc's step, so a fresh clone runs after make);
 *   lcnc_user      as root: the ordinary user the whole bench then runs as (LinuxCNC's
 *                  rtapi_app refuses root, and the bench's segments are its user's);
 *   lcnc_become    as root, once the run directory is claimed for that user: become it;
 *   lcnc_prepare   the configuration's copy and the program in <run>/linuxcnc/, the
 *                  program checked with LinuxCNC's interpreter before anything moves;
 *   lcnc_lock      one LinuxCNC per host: hil's lock, and no other LinuxCNC running;
 *   lcnc_start     the linuxcnc script (once the instance's shared memory exists);
 *   lcnc_poll, lcnc_reaped   the supervisor's hooks (hil/supervise.h): a LinuxCNC
 *                  process that dies before the run's end is named, and stops the run;
 *   lcnc_finish    LinuxCNC shut down by its script (or by signals, after a failure),
 *                  and nothing of it left: no process, no SysV segment, no lock;
 *   lcnc_collect   before the instance's memory goes: the HAL component's exchange
 *                  counts (ctlport_peek);
 *   lcnc_report    what LinuxCNC said and did, into summary.json's object; whether the
 *                  run counts as a success.
 * One struct lcnc per run; not thread-safe. */
#ifndef HIL_HIL_LINUXCNC_H
#define HIL_HIL_LINUXCNC_H

#include <stdbool.h>
#include <stdint.h>
#include <sys/types.h>

#include <jansson.h>

#include "ctlport/ctlport.h"
#include "node/inst.h"
#include "scenario/scenario.h"

/* The user a root hil run runs LinuxCNC benches as (scripts/deps.sh creates it). */
#define LCNC_BENCH_USER "hilbench"
/* hil's own lock: one LinuxCNC per host (LinuxCNC's SysV keys are fixed). */
#define LCNC_HOST_LOCK "/tmp/hilbench-linuxcnc.lock"

#define LCNC_MAX_WATCH 16

struct lcnc {
    /* Set before lcnc_check. */
    const struct scenario *s;
    const char *instance;
    const char *outdir;       /* the run directory */
    const char *bindir;       /* hil's directory: the checkout's build */
    bool quiet;
    /* Found or made. */
    char srcroot[1024];       /* the checkout (linuxcnc/hil-display below it) */
    char module[1200];        /* this build's hilbench.so */
    char confdir[1100];       /* <run>/linuxcnc */
    char ini[1200];           /* the run's INI */
    char program[512];        /* the scenario's G-code program, as it named it */
    uid_t uid;                /* lcnc_user: the bench user, when root */
    gid_t gid;
    char user[64], home[512];
    bool as_user;
    int lock_fd;
    pid_t script;             /* the linuxcnc script, our child */
    int script_status;
    bool script_done;
    int64_t started_ns;
    struct inst *in;          /* the instance (its clock names rtapi_app's pid) */
    struct {
        pid_t pid;
        char comm[32];
        int missed;           /* scans in a row that did not find it */
        bool gone;
    } watch[LCNC_MAX_WATCH];  /* LinuxCNC's long-lived processes, once seen */
    int nwatch;
    int64_t next_scan_ns;
    pid_t rtapi;              /* the servo thread's process (the clock's "linuxcnc") */
    bool failed;              /* a process died before the run's end */
    struct ctlport_state port;/* lcnc_collect */
    bool have_port;
    uint64_t sysv_removed;    /* segments LinuxCNC left and lcnc_finish removed */
    int killed_leftovers;
};

int lcnc_check(struct lcnc *l);
int lcnc_user(struct lcnc *l);
int lcnc_become(struct lcnc *l);

/* The run's copy of the configuration; gcode_out and ini_out get the paths the
 * resolved scenario.ini names (relative to the run directory). */
int lcnc_prepare(struct lcnc *l, char *gcode_out, size_t glen, char *ini_out, size_t ilen);

int lcnc_lock(struct lcnc *l);
int lcnc_start(struct lcnc *l, struct inst *in);

/* Supervisor hooks (arg: the struct lcnc). */
int lcnc_poll(void *arg);
int lcnc_reaped(void *arg, pid_t pid, int status);

/* abort: the run failed or was stopped; otherwise LinuxCNC ends by itself once the
 * run is over (its display exits, its script cleans up). */
void lcnc_finish(struct lcnc *l, bool abort);

void lcnc_collect(struct lcnc *l);

/* Adds "controller" and the "linuxcnc.*" keys to summary (killed: the bench saw
 * LinuxCNC's following-error trip; ended_by: "controller" when the log ends on its
 * word, "duration" at end_tick, "stopped"). Prints what LinuxCNC said. Returns 0 when
 * the program ended or LinuxCNC's limit tripped, -1 when the run failed (an error of
 * LinuxCNC's, the program still running at the end of duration_s). */
int lcnc_report(struct lcnc *l, json_t *summary, bool killed, const char *ended_by);

#endif
