/* hilbench: LinuxCNC's HAL component of the bench. Loaded into LinuxCNC as a realtime
 * module (`loadrt hilbench instance=NAME`), it takes the controller's side of the
 * bench (ctlport/ctlport.h): LinuxCNC's own loops drive the simulated axis through
 * it as they would drive a machine through a Mesa card.
 *
 * It reads like a hostmot2 board with a 7i77 (the drivers a real machine's HAL file
 * already uses), so a real configuration needs only its nets renamed:
 *   functions  hilbench.read   first in the servo thread: the encoders as the bench's
 *                              previous servo cycle left them
 *              hilbench.write  last, after motion and pid: the analog outputs
 *   encoders   hilbench.encoder.NN.{count,rawcounts,position,velocity,reset}, scale
 *              (counts per user unit, as hm2's): encoder 2j is joint j's motor encoder
 *              (the bench's 20-bit rotary encoder, table-equivalent), 2j+1 its linear
 *              scale at the bench's interface resolution
 *   analog     hilbench.analogoutN (the drive's torque command in user units),
 *              hilbench.analogena (the drive enable), and -scalemax, -minlim, -maxlim
 *              as on a 7i77: volts = analogoutN / scalemax * 10
 *   per joint  hilbench.N.fault for joint.N.amp-fault-in (the bench is gone, or ended
 *              without LinuxCNC's word); the logged view of LinuxCNC's loops:
 *              hilbench.N.{motor-pos-cmd,motor-pos-fb,vel-cmd,acc-cmd,vel-fb,f-error}
 *              and hilbench.N.f-errored (its following-error trip)
 *   the run    hilbench.end-run in: the program ended (the display program sets it);
 *              the run ends hilbench.end-tail seconds of bench time later, or that long
 *              after LinuxCNC's following-error trip, whichever comes first;
 *              hilbench.bench-time, .running (the bench runs and the encoders count),
 *              .ended out; hilbench.hold out, for motion.feed-inhibit: true until the
 *              bench time reaches the hilbench.start-time parameter ([motion] start_s)
 *              and after the run, so the first move starts at a tick of the bench
 * Units: user units per metre in hilbench.length-units (1000: a configuration in mm).
 *
 * Lockstep: hilbench.read waits for the bench, so each servo period of LinuxCNC is one
 * servo cycle of the bench, whatever the host's load (SERVO_PERIOD must be the bench's
 * servo cycle). Realtime: it never waits; LinuxCNC's thread keeps its own timer.
 *
 * Joints: axes=xy (hil run's [HILBENCH] AXES) makes joint j the bench's axis axes[j],
 * each with its encoders 2j and 2j+1, analogoutj and hilbench.j.*; one drive enable
 * and one run for all, as on a 7i77 that drives several axes.
 *
 * All bench work happens in the servo thread; rtapi_app_main only joins the bench. */
#include "rtapi.h"
#include "rtapi_app.h"
#include "hal.h"

#include "common/timeutil.h"
#include "ctlport/ctlport.h"
#include "shm/seg.h"

MODULE_AUTHOR("hilbench");
MODULE_DESCRIPTION("hilbench: the HIL bench's axis as LinuxCNC's I/O (encoders, analog out)");
MODULE_LICENSE("GPL");

static char *instance = "hil";
RTAPI_MP_STRING(instance, "bench instance to join (hil run --instance)");
static char *axes = "x";
RTAPI_MP_STRING(axes, "the bench's axes, one letter each in the bench's order: joint j is axis "
                      "axes[j] (hil run writes [HILBENCH] AXES)");
static int joints = 0;
RTAPI_MP_INT(joints, "joints (0: one per axis; otherwise it must be that)");

#define NAME "hilbench"
#define JOINTS_MAX CTLPORT_MAX_AXES
#define WAIT_CHUNK_NS 100000000 /* lockstep: how often a wait looks at the supervisor */

struct enc_pins {
    hal_s32_t *count, *rawcounts;
    hal_float_t *position, *velocity;
    hal_bit_t *reset;
    hal_float_t scale;
    int64_t offset;   /* raw counts at the latest reset */
    int64_t raw;      /* the bench's counts */
    int64_t last_raw; /* for the velocity */
    int64_t last_tick;
};

struct joint_pins {
    hal_float_t *analogout;
    hal_float_t scalemax, minlim, maxlim;
    hal_bit_t *fault;
    hal_float_t *pos_cmd, *pos_fb, *vel_cmd, *acc_cmd, *vel_fb, *ferror;
    hal_bit_t *ferrored;
};

struct hb {
    hal_bit_t *analogena, *end_run, *running, *ended, *fault, *hold;
    hal_float_t *bench_time;
    hal_float_t end_tail, length_units, start_time;
    struct enc_pins enc[2 * JOINTS_MAX];
    struct joint_pins j[JOINTS_MAX];
    struct ctlport port;
    int state;        /* the last ctlport_begin's answer */
    bool end_asked;
    bool bench_gone;  /* the supervisor vanished while LinuxCNC waited */
    int64_t frame_ns;
};

static int comp_id;
static struct hb *hb;
static volatile sig_atomic_t exiting;
static char clock_name[SHM_NAME_MAX];

/* The supervisor (hil run) holds the clock's lock for the run: when nobody does, the
 * bench is gone and nothing will ever release the next cycle. */
static bool supervisor_alive(void)
{
    struct hb_err e;
    return shm_seg_holder(clock_name, &e) > 0;
}

static void update_encoder(struct enc_pins *p, int64_t raw, int64_t tick, double frame_s)
{
    p->raw = raw;
    if (*p->reset)
        p->offset = raw;
    double scale = p->scale != 0 ? p->scale : 1;
    int64_t c = raw - p->offset;
    *p->rawcounts = (rtapi_s32)raw;
    *p->count = (rtapi_s32)c;
    *p->position = (double)c / scale;
    if (p->last_tick >= 0 && tick > p->last_tick)
        *p->velocity = (double)(raw - p->last_raw) / scale / ((tick - p->last_tick) * frame_s);
    p->last_raw = raw;
    p->last_tick = tick;
}

static void do_read(void *arg, long period)
{
    struct hb *h = arg;
    if (h->state == CTLPORT_OVER)
        return; /* holds what it last said */
    struct ctlport_in in;
    int rc;
    for (;;) {
        rc = ctlport_begin(&h->port, period, h->port.lockstep ? hb_now_ns() + WAIT_CHUNK_NS
                                                             : SHM_DEADLINE_NONE,
                           &in);
        if (rc != -ETIMEDOUT)
            break;
        if (exiting || !supervisor_alive()) {
            h->bench_gone = true;
            rc = CTLPORT_OVER;
            break;
        }
    }
    if (rc == -ERANGE)
        rtapi_print_msg(RTAPI_MSG_ERR,
                        NAME ": the servo thread's period is %ld ns, the bench's servo cycle "
                        "%lld ns: in lockstep they must be equal ([EMCMOT] SERVO_PERIOD)\n",
                        period, (long long)(h->port.n.horizon * h->frame_ns));
    else if (rc < 0)
        rtapi_print_msg(RTAPI_MSG_ERR, NAME ": the bench's encoder lines: %s\n", strerror(-rc));
    if (rc < 0) {
        rc = CTLPORT_OVER;
        h->bench_gone = true; /* the fault pin: LinuxCNC takes the machine off */
    }
    h->state = rc < 0 ? CTLPORT_OVER : rc;
    if (h->state == CTLPORT_OVER) {
        enum ctlport_end_why why = ctlport_ended(&h->port);
        bool ours = why == CTLPORT_END_CONTROLLER && !h->bench_gone;
        static const char *const whys[] = {"", "on LinuxCNC's word", "at its end_tick",
                                           "stopped"};
        rtapi_print_msg(ours ? RTAPI_MSG_INFO : RTAPI_MSG_ERR,
                        NAME ": the bench's run is over (%s%s, rc %d)\n",
                        why < 4 ? whys[why] : "?", h->bench_gone ? ", the bench is gone" : "", rc);
        for (int j = 0; j < joints; j++)
            *h->j[j].fault = !ours;
        *h->fault = !ours;
        *h->running = 0;
        *h->ended = 1;
        *h->hold = 1;
        return;
    }
    if (h->state != CTLPORT_RUN)
        return;
    *h->bench_time = in.bench_s;
    /* Set before motion-controller runs in this period: the planner's first move
     * starts in the first servo cycle at or after start-time, a tick of the bench,
     * however long the display took to send the program. */
    *h->hold = in.bench_s < h->start_time;
    /* Running once the encoders say something: a recording gated by it (sampler's
     * enable) holds the bench's run and nothing before or after it. */
    *h->running = in.have_fb;
    if (in.have_fb) {
        double frame_s = h->frame_ns * 1e-9;
        for (int j = 0; j < joints; j++) {
            update_encoder(&h->enc[2 * j], in.ax[j].motor_counts, in.fb_tick, frame_s);
            update_encoder(&h->enc[2 * j + 1], in.ax[j].scale_counts, in.fb_tick, frame_s);
        }
    }
}

static double dac_volts(const struct joint_pins *j)
{
    double v = *j->analogout;
    if (v > j->maxlim)
        v = j->maxlim;
    if (v < j->minlim)
        v = j->minlim;
    return j->scalemax != 0 ? v / j->scalemax * 10.0 : 0;
}

static void do_write(void *arg, long period)
{
    (void)period;
    struct hb *h = arg;
    if (h->state != CTLPORT_RUN)
        return;
    if (*h->end_run && !h->end_asked) {
        h->end_asked = true;
        ctlport_request_end(&h->port, h->end_tail, "LinuxCNC's program ended");
    }
    double m = h->length_units != 0 ? 1.0 / h->length_units : 1e-3;
    char text[96] = "";
    struct ctlport_out o = {.enable = *h->analogena, .trip_text = text};
    for (int n = 0; n < joints; n++) {
        const struct joint_pins *j = &h->j[n];
        o.ax[n].u_v = dac_volts(j);
        o.ax[n].x_ref_m = *j->pos_cmd * m;
        o.ax[n].v_ref_mps = *j->vel_cmd * m;
        o.ax[n].a_ref_mps2 = *j->acc_cmd * m;
        o.ax[n].pos_fb_m = *j->pos_fb * m;
        o.ax[n].vel_fb_mps = *j->vel_fb * m;
        o.ax[n].fe_m = *j->ferror * m;
        o.ax[n].tripped = *j->ferrored;
        if (o.ax[n].tripped && !text[0])
            rtapi_snprintf(text, sizeof text,
                           "LinuxCNC: joint %d following error %.4f mm (f-errored)", n,
                           *j->ferror * m * 1e3);
    }
    ctlport_end(&h->port, &o);
    /* A trip ends the program too, and the trip's tick is the bench's: the run ends
     * end-tail after it, not after the display has noticed (its poll is wall-clock
     * time), so the coasting that follows is recorded the same each run. */
    if (h->port.s.tripped && !h->end_asked) {
        h->end_asked = true;
        ctlport_request_end(&h->port, h->end_tail, "LinuxCNC's following-error limit tripped");
    }
}

static int export_pins(struct hb *h)
{
    int r = 0;
    r |= hal_pin_bit_newf(HAL_IN, &h->analogena, comp_id, NAME ".analogena");
    r |= hal_pin_bit_newf(HAL_IN, &h->end_run, comp_id, NAME ".end-run");
    r |= hal_pin_bit_newf(HAL_OUT, &h->running, comp_id, NAME ".running");
    r |= hal_pin_bit_newf(HAL_OUT, &h->ended, comp_id, NAME ".ended");
    r |= hal_pin_bit_newf(HAL_OUT, &h->fault, comp_id, NAME ".fault");
    r |= hal_pin_float_newf(HAL_OUT, &h->bench_time, comp_id, NAME ".bench-time");
    r |= hal_pin_bit_newf(HAL_OUT, &h->hold, comp_id, NAME ".hold");
    r |= hal_param_float_newf(HAL_RW, &h->start_time, comp_id, NAME ".start-time");
    r |= hal_param_float_newf(HAL_RW, &h->end_tail, comp_id, NAME ".end-tail");
    r |= hal_param_float_newf(HAL_RW, &h->length_units, comp_id, NAME ".length-units");
    for (int i = 0; i < 2 * joints; i++) {
        struct enc_pins *e = &h->enc[i];
        r |= hal_pin_s32_newf(HAL_OUT, &e->count, comp_id, NAME ".encoder.%02d.count", i);
        r |= hal_pin_s32_newf(HAL_OUT, &e->rawcounts, comp_id, NAME ".encoder.%02d.rawcounts", i);
        r |= hal_pin_float_newf(HAL_OUT, &e->position, comp_id, NAME ".encoder.%02d.position", i);
        r |= hal_pin_float_newf(HAL_OUT, &e->velocity, comp_id, NAME ".encoder.%02d.velocity", i);
        r |= hal_pin_bit_newf(HAL_IN, &e->reset, comp_id, NAME ".encoder.%02d.reset", i);
        r |= hal_param_float_newf(HAL_RW, &e->scale, comp_id, NAME ".encoder.%02d.scale", i);
        if (r)
            return r;
        e->scale = 1;
        e->last_tick = -1;
    }
    for (int n = 0; n < joints; n++) {
        struct joint_pins *j = &h->j[n];
        r |= hal_pin_float_newf(HAL_IN, &j->analogout, comp_id, NAME ".analogout%d", n);
        r |= hal_param_float_newf(HAL_RW, &j->scalemax, comp_id, NAME ".analogout%d-scalemax", n);
        r |= hal_param_float_newf(HAL_RW, &j->minlim, comp_id, NAME ".analogout%d-minlim", n);
        r |= hal_param_float_newf(HAL_RW, &j->maxlim, comp_id, NAME ".analogout%d-maxlim", n);
        r |= hal_pin_bit_newf(HAL_OUT, &j->fault, comp_id, NAME ".%d.fault", n);
        r |= hal_pin_float_newf(HAL_IN, &j->pos_cmd, comp_id, NAME ".%d.motor-pos-cmd", n);
        r |= hal_pin_float_newf(HAL_IN, &j->pos_fb, comp_id, NAME ".%d.motor-pos-fb", n);
        r |= hal_pin_float_newf(HAL_IN, &j->vel_cmd, comp_id, NAME ".%d.vel-cmd", n);
        r |= hal_pin_float_newf(HAL_IN, &j->acc_cmd, comp_id, NAME ".%d.acc-cmd", n);
        r |= hal_pin_float_newf(HAL_IN, &j->vel_fb, comp_id, NAME ".%d.vel-fb", n);
        r |= hal_pin_float_newf(HAL_IN, &j->ferror, comp_id, NAME ".%d.f-error", n);
        r |= hal_pin_bit_newf(HAL_IN, &j->ferrored, comp_id, NAME ".%d.f-errored", n);
        j->scalemax = 10;
        j->minlim = -10;
        j->maxlim = 10;
    }
    h->end_tail = 0.5;
    h->length_units = 1000;
    if (!r)
        *h->hold = 1; /* until the bench's first cycle says otherwise */
    return r;
}

/* axes= names each axis once, from the bench's x, y, z. */
static int parse_axes(const char *names[JOINTS_MAX], char store[JOINTS_MAX][2])
{
    int n = 0;
    for (const char *c = axes; *c; c++) {
        if (n == JOINTS_MAX || !strchr("xyz", *c) || strchr(c + 1, *c))
            return -1;
        store[n][0] = *c;
        store[n][1] = 0;
        names[n] = store[n];
        n++;
    }
    return n;
}

int rtapi_app_main(void)
{
    const char *names[JOINTS_MAX] = {0};
    static char store[JOINTS_MAX][2];
    int n = parse_axes(names, store);
    if (n <= 0 || (joints != 0 && joints != n)) {
        rtapi_print_msg(RTAPI_MSG_ERR,
                        NAME ": axes=%s joints=%d: axes is one letter of x, y, z per joint, "
                        "each once (at most %d), and joints, when given, their number\n",
                        axes, joints, JOINTS_MAX);
        return -EINVAL;
    }
    joints = n;
    comp_id = hal_init(NAME);
    if (comp_id < 0)
        return comp_id;
    hb = hal_malloc(sizeof *hb);
    if (!hb) {
        hal_exit(comp_id);
        return -ENOMEM;
    }
    memset(hb, 0, sizeof *hb);
    struct hb_err e = {0};
    int rc = shm_name(clock_name, sizeof clock_name, instance, "clock", &e);
    if (rc == 0)
        rc = ctlport_open(&hb->port,
                          &(struct ctlport_cfg){.instance = instance,
                                                .name = "linuxcnc",
                                                .naxes = n,
                                                .axes = {names[0], names[1], names[2]},
                                                .wait = SHM_WAIT_SPIN_FUTEX,
                                                .stop = &exiting},
                          &e);
    /* An axis of the bench that no joint serves would wait for its command for ever:
     * the bench's further axes are its plant stages plantd.NAME (node/topo.h). */
    for (const char *c = "xyz"; rc == 0 && *c; c++) {
        char part[16];
        rtapi_snprintf(part, sizeof part, "plantd.%c", *c);
        if (!strchr(axes, *c) && shm_clock_part_index(&hb->port.n.clock, part) >= 0) {
            ctlport_close(&hb->port);
            rc = hb_err_set(&e, -EINVAL, "the bench has axis %c and axes=%s does not serve it "
                             "(loadrt hilbench axes=[HILBENCH]AXES)", *c, axes);
        }
    }
    if (rc < 0) {
        rtapi_print_msg(RTAPI_MSG_ERR,
                        NAME ": cannot join bench '%s': %s (hil run starts LinuxCNC once the "
                        "bench is up)\n",
                        instance, e.msg);
        hal_exit(comp_id);
        return rc;
    }
    hb->frame_ns = hb->port.n.period_ns;
    hb->state = CTLPORT_WAIT;
    if ((rc = export_pins(hb)) ||
        (rc = hal_export_funct(NAME ".read", do_read, hb, 1, 0, comp_id)) ||
        (rc = hal_export_funct(NAME ".write", do_write, hb, 1, 0, comp_id))) {
        rtapi_print_msg(RTAPI_MSG_ERR, NAME ": cannot export its pins and functions (%d)\n", rc);
        ctlport_close(&hb->port);
        hal_exit(comp_id);
        return rc < 0 ? rc : -EINVAL;
    }
    rtapi_print_msg(RTAPI_MSG_INFO, NAME ": joined bench '%s' (%s)\n", instance,
                    hb->port.lockstep ? "lockstep" : "realtime");
    hal_ready(comp_id);
    return 0;
}

void rtapi_app_exit(void)
{
    exiting = 1;
    if (hb)
        ctlport_close(&hb->port);
    hal_exit(comp_id);
}
