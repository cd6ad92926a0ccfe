/* The CAN frame layer (can/canopen.h) on any host: every frame's bytes against the
 * documented layout, the classification of malformed and foreign frames, the torque
 * scaling and its equality with the ADC model at an LSB of 0.01 V, the SYNC counter and
 * the cycle recovered from it, the NMT state machine, controlword and statusword. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "can/canopen.h"
#include "iod/ifmodel.h"
#include "tests/check.h"

#define NODE 5

static int bytes_are(const struct canopen_frame *f, const uint8_t *want, int n)
{
    return f->len == n && !memcmp(f->data, want, (size_t)n);
}

static enum canopen_kind dec(const struct canopen_frame *f, enum canopen_role r,
                             struct canopen_msg *m)
{
    return canopen_decode(f, NODE, r, m);
}

int main(void)
{
    struct canopen_frame f;
    struct canopen_msg m;

    CHECK_CASE("NMT: id 0x000, [command, node]; for us, for all, for another node")
    {
        canopen_nmt_pack(&f, CANOPEN_NMT_STOP, NODE);
        CHECK(f.id == 0x000 && bytes_are(&f, (const uint8_t[]){0x02, NODE}, 2), "id %x len %d",
              f.id, f.len);
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_NMT && m.u.nmt.cmd == 2, "kind %d",
              m.kind);
        canopen_nmt_pack(&f, CANOPEN_NMT_START, 0);
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_NMT, "all nodes: kind %d", m.kind);
        canopen_nmt_pack(&f, CANOPEN_NMT_START, NODE + 1);
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_OTHER, "other node: kind %d", m.kind);
        canopen_nmt_pack(&f, 0x33, NODE);
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_BAD, "unknown command: kind %d",
              m.kind);
    }

    CHECK_CASE("SYNC: id 0x080, one byte counter 1..240; 0, 241 and other lengths are bad")
    {
        canopen_sync_pack(&f, 17);
        CHECK(f.id == 0x080 && bytes_are(&f, (const uint8_t[]){17}, 1), "id %x", f.id);
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_SYNC && m.u.sync_counter == 17, "%d",
              m.kind);
        f.data[0] = 0;
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_BAD, "counter 0: %d", m.kind);
        f.data[0] = 241;
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_BAD, "counter 241: %d", m.kind);
        f.data[0] = 3;
        f.len = 0;
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_BAD, "length 0: %d", m.kind);
        f.len = 2;
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_BAD, "length 2: %d", m.kind);
    }

    CHECK_CASE("RPDO1: 0x200+N, controlword LE, torque int16 LE, counter; decodes back")
    {
        canopen_rpdo_pack(&f, NODE, &(struct canopen_rpdo){0x000F, -2, 200});
        CHECK(f.id == 0x205 && bytes_are(&f, (const uint8_t[]){0x0F, 0x00, 0xFE, 0xFF, 200}, 5),
              "id %x len %d %02x %02x %02x %02x %02x", f.id, f.len, f.data[0], f.data[1],
              f.data[2], f.data[3], f.data[4]);
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_RPDO &&
                  m.u.rpdo.controlword == 0x000F && m.u.rpdo.torque_pm == -2 &&
                  m.u.rpdo.counter == 200,
              "kind %d cw %x t %d c %d", m.kind, m.u.rpdo.controlword, m.u.rpdo.torque_pm,
              m.u.rpdo.counter);
        canopen_rpdo_pack(&f, NODE, &(struct canopen_rpdo){0x0006, 1000, 1});
        CHECK(bytes_are(&f, (const uint8_t[]){0x06, 0x00, 0xE8, 0x03, 1}, 5), "1000 = E8 03");
        CHECK(dec(&f, CANOPEN_ROLE_MASTER, &m) == CANOPEN_UNKNOWN,
              "the master does not take RPDOs: %d", m.kind);
    }

    CHECK_CASE("TPDO1/TPDO2: 0x180+N / 0x280+N, int32 LE position, u16, counter")
    {
        canopen_tpdo1_pack(&f, NODE, &(struct canopen_tpdo1){-3, 0x0237, 9});
        CHECK(f.id == 0x185 &&
                  bytes_are(&f, (const uint8_t[]){0xFD, 0xFF, 0xFF, 0xFF, 0x37, 0x02, 9}, 7),
              "TPDO1 id %x", f.id);
        CHECK(dec(&f, CANOPEN_ROLE_MASTER, &m) == CANOPEN_TPDO1 && m.u.tpdo1.position == -3 &&
                  m.u.tpdo1.statusword == 0x0237 && m.u.tpdo1.counter == 9,
              "kind %d pos %d", m.kind, m.u.tpdo1.position);
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_UNKNOWN,
              "the drive does not take TPDOs");
        canopen_tpdo2_pack(&f, NODE, &(struct canopen_tpdo2){0x12345678, 0x0104, 240});
        CHECK(f.id == 0x285 &&
                  bytes_are(&f, (const uint8_t[]){0x78, 0x56, 0x34, 0x12, 0x04, 0x01, 240}, 7),
              "TPDO2 id %x", f.id);
        CHECK(dec(&f, CANOPEN_ROLE_MASTER, &m) == CANOPEN_TPDO2 &&
                  m.u.tpdo2.scale == 0x12345678 && m.u.tpdo2.flags == 0x0104 &&
                  m.u.tpdo2.counter == 240,
              "kind %d", m.kind);
    }

    CHECK_CASE("heartbeat 0x700+N and EMCY 0x080+N; the master takes them")
    {
        canopen_heartbeat_pack(&f, NODE, CANOPEN_STATE_OPERATIONAL);
        CHECK(f.id == 0x705 && bytes_are(&f, (const uint8_t[]){0x05}, 1), "hb id %x", f.id);
        CHECK(dec(&f, CANOPEN_ROLE_MASTER, &m) == CANOPEN_HEARTBEAT && m.u.state == 5, "%d",
              m.kind);
        f.data[0] = 0x33;
        CHECK(dec(&f, CANOPEN_ROLE_MASTER, &m) == CANOPEN_BAD, "unknown state: %d", m.kind);
        canopen_emcy_pack(&f, NODE, &(struct canopen_emcy){0x7300, 0x01, 0x0004});
        CHECK(f.id == 0x085 &&
                  bytes_are(&f, (const uint8_t[]){0x00, 0x73, 0x01, 0x04, 0x00, 0, 0, 0}, 8),
              "emcy id %x", f.id);
        CHECK(dec(&f, CANOPEN_ROLE_MASTER, &m) == CANOPEN_EMCY && m.u.emcy.code == 0x7300 &&
                  m.u.emcy.flags == 4,
              "%d", m.kind);
    }

    CHECK_CASE("malformed: wrong length, extended and remote frames on our ids are bad")
    {
        canopen_rpdo_pack(&f, NODE, &(struct canopen_rpdo){0x000F, 0, 1});
        for (int len = 0; len <= 8; len++) {
            f.len = (uint8_t)len;
            enum canopen_kind k = dec(&f, CANOPEN_ROLE_DRIVE, &m);
            CHECK(len == 5 ? k == CANOPEN_RPDO : k == CANOPEN_BAD, "len %d: kind %d", len, k);
        }
        f.len = 5;
        f.rtr = true;
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_BAD, "rtr: %d", m.kind);
        f.rtr = false;
        f.eff = true;
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_BAD, "eff 0x205: %d", m.kind);
        f.id = 0x1ABCD205; /* extended id whose low bits look like ours */
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_OTHER, "eff 0x1ABCD205: %d", m.kind);
    }

    CHECK_CASE("our node number with a function not served is unknown; other nodes are other")
    {
        static const uint32_t unknown[] = {0x300, 0x380, 0x400, 0x480,
                                           0x500, 0x580, 0x600, 0x000};
        for (unsigned i = 0; i < sizeof unknown / sizeof unknown[0]; i++) {
            f = (struct canopen_frame){.id = unknown[i] + NODE, .len = 8};
            CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_UNKNOWN, "id %x: %d", f.id,
                  m.kind);
        }
        f = (struct canopen_frame){.id = 0x201 + NODE, .len = 5, .data = {0x0F, 0, 0, 0, 1}};
        CHECK(dec(&f, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_OTHER, "node %d's RPDO: %d", NODE + 1,
              m.kind);
        f = (struct canopen_frame){.id = 0x123, .len = 8};
        CHECK(dec(&f, CANOPEN_ROLE_MASTER, &m) == CANOPEN_OTHER, "0x123: %d", m.kind);
    }

    CHECK_CASE("torque: u / 0.01 V rounded, clipped to int16, NaN 0; back pm * 0.01 V")
    {
        CHECK(canopen_torque_pm_from_v(10.0) == 1000, "10 V: %d",
              canopen_torque_pm_from_v(10.0));
        CHECK(canopen_torque_pm_from_v(-10.0) == -1000, "-10 V");
        CHECK(canopen_torque_pm_from_v(0.0149) == 1 && canopen_torque_pm_from_v(0.0151) == 2,
              "rounding");
        CHECK(canopen_torque_pm_from_v(-0.0151) == -2, "negative rounding");
        CHECK(canopen_torque_pm_from_v(400.0) == 32767 &&
                  canopen_torque_pm_from_v(-400.0) == -32768,
              "clipping");
        CHECK(canopen_torque_pm_from_v(NAN) == 0, "NaN");
        CHECK(canopen_torque_v(-1000) == -10.0 && canopen_torque_v(1) == 0.01, "back");
        double worst = 0;
        for (int i = -100000; i <= 100000; i++) {
            double u = i * 1e-4 + 3.3e-6;
            double err = fabs(canopen_torque_v(canopen_torque_pm_from_v(u)) - u);
            if (err > worst)
                worst = err;
        }
        CHECK(worst <= 0.005 + 1e-12, "quantisation error up to %.6g V (half of 0.01 V)",
              worst);
    }

    CHECK_CASE("the bus quantises exactly as an 11-bit ADC over +-10.24 V (LSB 0.01 V)")
    {
        struct scenario s;
        memset(&s, 0, sizeof s);
        s.iod.adc_range_v = 10.24;
        s.iod.adc_bits = 11;
        s.iod.enc_res_m = 1e-6;
        s.plant.scale_res_m = 1e-7;
        s.bench.frame_hz = 10000;
        struct ifmodel im;
        ifmodel_init(&im, &s);
        CHECK(im.lsb_v == CANOPEN_V_PER_PERMILLE, "ADC LSB %.17g", im.lsb_v);
        int differ = 0;
        for (int i = -100000; i <= 100000; i++) {
            double u = i * 1.0e-4 * 1.0000001 + 1e-9 * (i % 7);
            int32_t fl = 0;
            double adc = ifmodel_adc(&im, u, i, &fl);
            double bus = canopen_torque_v(canopen_torque_pm_from_v(u));
            if (adc != bus && differ++ < 3)
                CHECK(0, "u %.17g: ADC %.17g, bus %.17g", u, adc, bus);
        }
        CHECK(differ == 0, "%d of 200001 voltages differ", differ);
    }

    CHECK_CASE("SYNC counter 1..240 and the cycle recovered near the expected one")
    {
        CHECK(canopen_sync_counter(0) == 1 && canopen_sync_counter(239) == 240 &&
                  canopen_sync_counter(240) == 1,
              "counters");
        int bad = 0;
        for (int64_t exp = 0; exp < 2000; exp += 7)
            for (int64_t d = -119; d <= 120; d++) {
                int64_t c = exp + d;
                if (c < 0)
                    continue;
                if (canopen_cycle_of_counter(canopen_sync_counter(c), exp) != c)
                    bad++;
            }
        CHECK(bad == 0, "%d cycles not recovered", bad);
        CHECK(canopen_cycle_of_counter(0, 5) == INT64_MIN &&
                  canopen_cycle_of_counter(241, 5) == INT64_MIN,
              "invalid counters");
        CHECK(canopen_cycle_of_counter(240, 0) == -1, "the counter before cycle 0: %lld",
              (long long)canopen_cycle_of_counter(240, 0));
    }

    CHECK_CASE("NMT state machine, controlword, statusword")
    {
        uint8_t st = CANOPEN_STATE_PREOP;
        st = canopen_nmt_next(st, CANOPEN_NMT_START);
        CHECK(st == CANOPEN_STATE_OPERATIONAL, "start: %x", st);
        st = canopen_nmt_next(st, CANOPEN_NMT_STOP);
        CHECK(st == CANOPEN_STATE_STOPPED, "stop: %x", st);
        st = canopen_nmt_next(st, CANOPEN_NMT_RESET_NODE);
        CHECK(st == CANOPEN_STATE_PREOP, "reset: %x", st);
        CHECK(canopen_nmt_next(st, 0x55) == st, "unknown command keeps the state");
        CHECK(canopen_cw_enables(0x000F) && canopen_cw_enables(0x010F) &&
                  !canopen_cw_enables(0x0006) && !canopen_cw_enables(0x008F) &&
                  !canopen_cw_enables(0x0007),
              "controlword");
        CHECK(canopen_statusword(CANOPEN_STATE_OPERATIONAL, true, false) == 0x0237,
              "enabled %04x", canopen_statusword(CANOPEN_STATE_OPERATIONAL, true, false));
        CHECK(canopen_statusword(CANOPEN_STATE_OPERATIONAL, false, false) == 0x0231,
              "ready %04x", canopen_statusword(CANOPEN_STATE_OPERATIONAL, false, false));
        CHECK(canopen_statusword(CANOPEN_STATE_STOPPED, true, true) == 0x02D0, "stopped %04x",
              canopen_statusword(CANOPEN_STATE_STOPPED, true, true));
    }

    CHECK_CASE("positions as int32: the stroke passes unchanged, 2^31 wraps")
    {
        CHECK(canopen_pos32(39321600) == 39321600 && canopen_pos32(-5) == -5, "in range");
        CHECK(canopen_pos32((int64_t)1 << 31) == INT32_MIN, "wrap %d",
              canopen_pos32((int64_t)1 << 31));
    }

    return check_done();
}
