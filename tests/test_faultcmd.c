/* test_faultcmd: manual fault commands (faultd/faultcmd.h) without LCM or processes.
 *
 * The reference for what a manual fault does is the scenario's own [fault.NAME]
 * section of the same kind, switched at the same ticks: both must give the same
 * command and feedback paths frame for frame. The recorded event must give the
 * command back exactly (the replay of a run depends on it), the command log must
 * keep a restarted faultd's tick consistent with what it published before, and the
 * replay script must round-trip. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "check.h"
#include "faultd/faultcmd.h"
#include "msg/faultlcm.h"

static struct scenario S;

static int load(char *const *sets, int n)
{
    struct hb_err e;
    scenario_free(&S);
    if (scenario_load(&S, "scenarios/default.ini", sets, n, &e) < 0) {
        printf("cannot load the scenario: %s\n", e.msg);
        return -1;
    }
    return 0;
}

static int64_t line_a[FAULTS_DELAY_FRAMES][2], line_b[FAULTS_DELAY_FRAMES][2];

/* A state sequence that moves both channels and reverses. */
static hil_state_t state_at(int64_t k)
{
    hil_state_t st = {.tick = k};
    st.motor_counts = (int64_t)llround(4000 * sin(k * 0.01)) + 3 * k;
    st.scale_counts = (int64_t)llround(900 * sin(k * 0.013 + 1)) - 2 * k;
    return st;
}

static hil_cmd_t cmd_at(int64_t k)
{
    return (hil_cmd_t){.tick = k, .u_v = 8 * sin(k * 0.02), .enable = true};
}

int main(void)
{
    static const struct {
        const char *kind;
        const char *sets[3]; /* the kind's own keys for the scenario section */
        struct faultcmd c;
    } kinds[] = {
        {"collision", {NULL}, {SCEN_FAULT_COLLISION, true, 0, 0}},
        {"saturation", {"fault.x.limit_v=2.5"}, {SCEN_FAULT_SATURATION, true, 0, 2.5}},
        {"encoder_loss", {"fault.x.channel=motor"}, {SCEN_FAULT_ENCODER_LOSS, true, SCEN_CH_MOTOR, 0}},
        {"delay", {"fault.x.delay_ms=3.2"}, {SCEN_FAULT_DELAY, true, 0, 3.2e-3}},
        {"noise", {"fault.x.sigma_m=2e-6", "fault.x.channel=scale"}, {SCEN_FAULT_NOISE, true, SCEN_CH_SCALE, 2e-6}},
        {"dropout", {"fault.x.p=0.3"}, {SCEN_FAULT_DROPOUT, true, 0, 0.3}},
        {"stuck", {"fault.x.channel=both"}, {SCEN_FAULT_STUCK, true, SCEN_CH_BOTH, 0}},
    };
    const int64_t on_k = 1000, off_k = 2500, end_k = 4000;
    for (size_t i = 0; i < sizeof kinds / sizeof kinds[0]; i++) {
        CHECK_CASE("manual %s switched at ticks %lld..%lld acts as a [fault] section with those "
                   "start_s/end_s, frame for frame",
                   kinds[i].kind, (long long)on_k, (long long)off_k) {
            char *sets[8];
            char k1[64], k2[64], k3[64];
            snprintf(k1, sizeof k1, "fault.x.kind=%s", kinds[i].kind);
            snprintf(k2, sizeof k2, "fault.x.start_s=%g", on_k / 10000.0);
            snprintf(k3, sizeof k3, "fault.x.end_s=%g", off_k / 10000.0);
            int n = 0;
            sets[n++] = k1;
            sets[n++] = k2;
            sets[n++] = k3;
            for (int j = 0; kinds[i].sets[j]; j++)
                sets[n++] = (char *)kinds[i].sets[j];
            if (load(sets, n) < 0) {
                CHECK(0, "scenario");
                break;
            }
            static struct faults ref;
            struct hb_err e;
            CHECK(faults_init(&ref, &S, line_a, &e) == 0, "%s", e.msg);
            load(NULL, 0);
            static struct faults man;
            CHECK(faults_init(&man, &S, line_b, &e) == 0, "%s", e.msg);
            struct faultcmd on = kinds[i].c, off = {kinds[i].c.kind, false, 0, 0};
            CHECK(faultcmd_normalize(&on, 10000) == 0 && faultcmd_normalize(&off, 10000) == 0,
                  "normalise");
            int diff = 0, evs = 0;
            for (int64_t k = 0; k < end_k; k++) {
                struct faults_event ev[4];
                faults_update(&ref, k, ev, 4);
                if (k == on_k)
                    evs += faultcmd_apply(&man, k, &on, ev);
                if (k == off_k)
                    evs += faultcmd_apply(&man, k, &off, ev);
                hil_cmd_t c = cmd_at(k);
                hil_drive_t d1, d2;
                faults_cmd(&ref, k, &c, &d1);
                faults_cmd(&man, k, &c, &d2);
                hil_state_t st = state_at(k);
                hil_fb_t f1, f2;
                faults_fb(&ref, k, &st, &f1);
                faults_fb(&man, k, &st, &f2);
                diff += d1.u_v != d2.u_v || d1.enable != d2.enable || d1.faults != d2.faults ||
                        f1.motor_counts != f2.motor_counts ||
                        f1.scale_counts != f2.scale_counts || f1.flags != f2.flags;
            }
            CHECK(evs == 2, "%d events, expected on and off", evs);
            CHECK(diff == 0, "%d of %lld frames differ from the [fault] section", diff,
                  (long long)end_k);
        }
    }

    CHECK_CASE("normalise: delay to whole frames within the line, p clipped, default channels, "
               "and a normalised value normalises to itself bit for bit") {
        struct faultcmd c = {SCEN_FAULT_DELAY, true, 0, 2.54e-3};
        CHECK(faultcmd_normalize(&c, 10000) == 0 && c.value == 25 / 10000.0 &&
                  c.channel == SCEN_CH_SCALE,
              "2.54 ms -> %g s on channel %d", c.value, c.channel);
        c = (struct faultcmd){SCEN_FAULT_DELAY, true, SCEN_CH_MOTOR, 10};
        CHECK(faultcmd_normalize(&c, 10000) == 0 && c.value == (FAULTS_DELAY_FRAMES - 1) / 10000.0 &&
                  c.channel == SCEN_CH_MOTOR,
              "10 s -> %g s (the line holds %d frames)", c.value, FAULTS_DELAY_FRAMES - 1);
        c = (struct faultcmd){SCEN_FAULT_DROPOUT, true, 0, 1.7};
        CHECK(faultcmd_normalize(&c, 10000) == 0 && c.value == 1 && c.channel == SCEN_CH_BOTH,
              "p %g channel %d", c.value, c.channel);
        c = (struct faultcmd){SCEN_FAULT_COLLISION, true, SCEN_CH_MOTOR, 5};
        CHECK(faultcmd_normalize(&c, 10000) == 0 && c.value == 0 && c.channel == 0,
              "collision has no channel or value: %d %g", c.channel, c.value);
        c = (struct faultcmd){7, true, 0, 0};
        CHECK(faultcmd_normalize(&c, 10000) == -EINVAL, "kind 7 is no kind");
        c = (struct faultcmd){SCEN_FAULT_NOISE, true, 0, NAN};
        CHECK(faultcmd_normalize(&c, 10000) == -EINVAL, "NaN sigma");
        c = (struct faultcmd){SCEN_FAULT_NOISE, true, 4, 1e-6};
        CHECK(faultcmd_normalize(&c, 10000) == -EINVAL, "channel 4");
        int bad = 0;
        static const uint32_t rates[] = {1000, 10000, 12345, 80000};
        for (int r = 0; r < 4; r++)
            for (int i = 0; i < 20000; i++) {
                struct faultcmd a = {SCEN_FAULT_DELAY, true, 0, i * 1.37e-5};
                faultcmd_normalize(&a, rates[r]);
                struct faultcmd b = a;
                faultcmd_normalize(&b, rates[r]);
                bad += memcmp(&a.value, &b.value, sizeof a.value) != 0;
            }
        CHECK(bad == 0, "%d delays changed when normalised again", bad);
    }

    CHECK_CASE("events: each change is one event whose text and value give the command back; "
               "applying the read-back commands to a fresh state gives the same events") {
        load(NULL, 0);
        static struct faults a, b;
        struct hb_err e;
        faults_init(&a, &S, line_a, &e);
        faults_init(&b, &S, line_b, &e);
        struct faultcmd seq[] = {
            {SCEN_FAULT_DELAY, true, 0, 2.5e-3},   {SCEN_FAULT_DELAY, true, 0, 2.5e-3},
            {SCEN_FAULT_DELAY, true, SCEN_CH_BOTH, 2.5e-3}, {SCEN_FAULT_NOISE, true, 0, 1.5e-6},
            {SCEN_FAULT_SATURATION, true, 0, 3},   {SCEN_FAULT_DROPOUT, true, SCEN_CH_MOTOR, 0.05},
            {SCEN_FAULT_STUCK, true, SCEN_CH_SCALE, 0}, {SCEN_FAULT_ENCODER_LOSS, true, 0, 0},
            {SCEN_FAULT_COLLISION, true, 0, 0},    {SCEN_FAULT_COLLISION, false, 0, 0},
            {SCEN_FAULT_COLLISION, false, 0, 0},   {SCEN_FAULT_DELAY, false, 0, 0},
            {SCEN_FAULT_NOISE, true, 0, 3e-7},
        };
        int n = (int)(sizeof seq / sizeof seq[0]), events = 0, bad = 0;
        for (int i = 0; i < n; i++) {
            struct faultcmd c = seq[i];
            faultcmd_normalize(&c, 10000);
            struct faults_event ev, ev2;
            if (faultcmd_apply(&a, 100 + i, &c, &ev) != 1)
                continue;
            events++;
            hil_event_t he = {.tick = 100 + i, .code = HIL_EV_FAULT, .on = ev.on, .value = ev.value};
            hil_msg_strcpy(he.source, sizeof he.source, "faultd");
            hil_msg_strcpy(he.text, sizeof he.text, ev.text);
            struct faultcmd back;
            if (faultcmd_from_event(&he, &back) < 0) {
                CHECK(0, "event '%s' not read back", ev.text);
                bad++;
                continue;
            }
            faultcmd_normalize(&back, 10000);
            if (faultcmd_apply(&b, 100 + i, &back, &ev2) != 1 || strcmp(ev.text, ev2.text) ||
                memcmp(&ev.value, &ev2.value, sizeof ev.value) || ev.on != ev2.on) {
                CHECK(0, "'%s' %a read back as '%s' %a", ev.text, ev.value, ev2.text, ev2.value);
                bad++;
            }
        }
        CHECK(events == 11, "%d events of 13 commands: the repeated delay and the second "
                            "collision off change nothing", events);
        CHECK(bad == 0 && memcmp(&a.s, &b.s, sizeof a.s) == 0, "the states differ");
        hil_event_t other = {.code = HIL_EV_FAULT, .on = 1};
        hil_msg_strcpy(other.source, sizeof other.source, "faultd");
        hil_msg_strcpy(other.text, sizeof other.text, "fault collision (collision) on");
        struct faultcmd c;
        CHECK(faultcmd_from_event(&other, &c) == -ENOENT, "a scenario fault is not manual");
        hil_msg_strcpy(other.text, sizeof other.text, "manual collision on");
        hil_msg_strcpy(other.source, sizeof other.source, "hil");
        CHECK(faultcmd_from_event(&other, &c) == -ENOENT, "only faultd's events count");
    }

    CHECK_CASE("command log: taken once; a restarted tick takes the entries it took before and "
               "nothing newer; a full log refuses") {
        load(NULL, 0);
        static struct faults f;
        static struct faultcmd_log log;
        memset(&log, 0, sizeof log);
        struct hb_err e;
        faults_init(&f, &S, line_a, &e);
        struct faultcmd on = {SCEN_FAULT_COLLISION, true, 0, 0};
        struct faultcmd noise = {SCEN_FAULT_NOISE, true, SCEN_CH_BOTH, 1e-6};
        struct faults_event ev[8];
        CHECK(faultcmd_log_take(&log, &f, 0, false, ev, 8) == 0, "empty");
        faultcmd_log_push(&log, &on);
        CHECK(faultcmd_log_take(&log, &f, 1, false, ev, 8) == 1 && f.s.manual_on == 1u,
              "collision at tick 1");
        CHECK(faultcmd_log_take(&log, &f, 2, false, ev, 8) == 0, "taken once");
        /* Tick 3 takes the noise, and faultd dies before committing tick 3. */
        struct faults_state committed = f.s;
        faultcmd_log_push(&log, &noise);
        CHECK(faultcmd_log_take(&log, &f, 3, false, ev, 8) == 1, "noise at tick 3");
        struct faultcmd off = {SCEN_FAULT_COLLISION, false, 0, 0};
        faultcmd_log_push(&log, &off); /* arrives while faultd restarts */
        f.s = committed;
        int n = faultcmd_log_take(&log, &f, 3, true, ev, 8);
        CHECK(n == 1 && strstr(ev[0].text, "noise") && (f.s.manual_on & (1u << SCEN_FAULT_COLLISION)),
              "the restarted tick 3 takes the noise again (%d events) and not the newer off", n);
        n = faultcmd_log_take(&log, &f, 4, false, ev, 8);
        CHECK(n == 1 && !ev[0].on && !(f.s.manual_on & 1u), "the off at tick 4 (%d)", n);
        CHECK(atomic_load(&log.taken) == 2, "taken %llu: committed entries only",
              (unsigned long long)atomic_load(&log.taken));
        int refused = 0;
        for (int i = 0; i < FAULTCMD_LOG_CAP + 10; i++)
            refused += faultcmd_log_push(&log, &on) == -ENOSPC;
        /* 3 pushed, 2 taken and committed: room for CAP - 1 more. */
        CHECK(refused == 11, "%d of %d refused, expected 11", refused, FAULTCMD_LOG_CAP + 10);
        CHECK(atomic_load(&log.written) - atomic_load(&log.taken) == FAULTCMD_LOG_CAP,
              "the log holds %d entries the loop has not taken",
              (int)(atomic_load(&log.written) - atomic_load(&log.taken)));
    }

    CHECK_CASE("script: written lines load back exactly and apply at their ticks; a bad line "
               "names its line") {
        char path[] = "/tmp/hil-faultcmd-XXXXXX";
        int fd = mkstemp(path);
        FILE *f = fdopen(fd, "w");
        struct faultcmd a = {SCEN_FAULT_DELAY, true, SCEN_CH_SCALE, 0.0012};
        struct faultcmd b = {SCEN_FAULT_DELAY, false, 0, 0};
        faultcmd_normalize(&a, 10000);
        fprintf(f, "# a comment\n\n");
        faultcmd_script_write(f, 50, &a);
        faultcmd_script_write(f, 80, &b);
        fclose(f);
        struct faultcmd_script s;
        struct hb_err e;
        CHECK(faultcmd_script_load(&s, path, 10000, &e) == 0, "%s", e.msg);
        const struct faultcmd *r = &s.v[0].c;
        CHECK(s.n == 2 && s.v[0].tick == 50 && r->kind == a.kind && r->on && r->channel == a.channel &&
                  !memcmp(&r->value, &a.value, sizeof a.value) && s.v[1].tick == 80,
              "%d lines", s.n);
        load(NULL, 0);
        static struct faults ft;
        faults_init(&ft, &S, line_a, &e);
        struct faults_event ev[4];
        int got = 0;
        for (int64_t k = 60; k < 100; k++) /* started at 60, as after a restart */
            got += faultcmd_script_take(&s, &ft, k, ev, 4);
        CHECK(got == 0 && !ft.s.manual_on,
              "tick 50 is before the start, and the off at 80 then changes nothing: %d events",
              got);
        faultcmd_script_free(&s);
        faultcmd_script_load(&s, path, 10000, &e);
        got = 0;
        for (int64_t k = 0; k < 100; k++)
            got += faultcmd_script_take(&s, &ft, k, ev, 4);
        CHECK(got == 2 && !ft.s.manual_on, "on at 50, off at 80: %d events", got);
        faultcmd_script_free(&s);
        f = fopen(path, "w");
        fprintf(f, "10 delay on scale 0x1p-9\n5 delay off - 0x0p+0\n");
        fclose(f);
        CHECK(faultcmd_script_load(&s, path, 10000, &e) == -EINVAL && strstr(e.msg, ":2:"),
              "ticks out of order: %s", e.msg);
        f = fopen(path, "w");
        fprintf(f, "10 bump on scale 0x1p-9\n");
        fclose(f);
        CHECK(faultcmd_script_load(&s, path, 10000, &e) == -EINVAL && strstr(e.msg, ":1:"),
              "unknown kind: %s", e.msg);
        unlink(path);
    }
    scenario_free(&S);
    CHECK_CASE("signed commands and answers: every field is covered, another key never "
               "verifies (the HMAC itself is checked against RFC 4231's vector)") {
        /* RFC 4231 test case 2 ("Jefe", "what do ya want for nothing?"), first 16 bytes,
         * through auth with the key padded: HMAC pads a short key with zeros itself, so
         * a 32-byte key of "Jefe" and 28 zeros is the same key. */
        uint8_t jefe[AUTH_KEY_BYTES] = {'J', 'e', 'f', 'e'};
        struct auth a;
        CHECK(auth_init(&a, jefe) == 0, "no HMAC-SHA256");
        struct auth_msg am = {0};
        static const char text[] = "what do ya want for nothing?";
        memcpy(am.b, text, sizeof text - 1);
        am.n = sizeof text - 1;
        uint8_t mac[AUTH_MAC_BYTES];
        static const uint8_t want[AUTH_MAC_BYTES] = {0x5b, 0xdc, 0xc1, 0x46, 0xbf, 0x60,
                                                     0x75, 0x4e, 0x6a, 0x04, 0x24, 0x26,
                                                     0x08, 0x95, 0x75, 0xc7};
        CHECK(auth_sign(&a, &am, mac) == 0 && !memcmp(mac, want, sizeof want),
              "HMAC-SHA256 of RFC 4231 case 2 differs");
        auth_free(&a);

        uint8_t k1[AUTH_KEY_BYTES], k2[AUTH_KEY_BYTES];
        for (int i = 0; i < AUTH_KEY_BYTES; i++)
            k1[i] = (uint8_t)i, k2[i] = (uint8_t)(i + 1);
        struct auth a1, a2;
        auth_init(&a1, k1);
        auth_init(&a2, k2);
        hil_faultcmd_t m = {.seq = 123456789, .kind = SCEN_FAULT_DELAY, .on = 1, .channel = 2,
                            .value = 2.5e-3};
        faultlcm_sign_cmd(&a1, &m);
        CHECK(faultlcm_verify_cmd(&a1, &m), "its own signature");
        CHECK(!faultlcm_verify_cmd(&a2, &m), "verified under another key");
        hil_faultcmd_t t = m;
        t.seq++;
        CHECK(!faultlcm_verify_cmd(&a1, &t), "seq not covered");
        t = m;
        t.kind = SCEN_FAULT_COLLISION;
        CHECK(!faultlcm_verify_cmd(&a1, &t), "kind not covered");
        t = m;
        t.on = 0;
        CHECK(!faultlcm_verify_cmd(&a1, &t), "on not covered");
        t = m;
        t.channel = 1;
        CHECK(!faultlcm_verify_cmd(&a1, &t), "channel not covered");
        t = m;
        t.value = nextafter(m.value, 1);
        CHECK(!faultlcm_verify_cmd(&a1, &t), "value not covered to the last bit");
        t = m;
        t.mac[15] ^= 1;
        CHECK(!faultlcm_verify_cmd(&a1, &t), "a changed MAC verified");
        hil_faultack_t k = {.seq = 5, .status = FAULTACK_TAKEN, .value = 1, .text = "taken"};
        faultlcm_sign_ack(&a1, &k);
        CHECK(faultlcm_verify_ack(&a1, &k) && !faultlcm_verify_ack(&a2, &k), "answer");
        hil_faultack_t k2b = k;
        k2b.text = "refused";
        CHECK(!faultlcm_verify_ack(&a1, &k2b), "the answer's text not covered");
        k2b = k;
        k2b.status = FAULTACK_REFUSED;
        CHECK(!faultlcm_verify_ack(&a1, &k2b), "the answer's status not covered");
        auth_free(&a1);
        auth_free(&a2);
    }

    return check_done();
}
