/* Fuzz target: the CANopen frame classifier (canopen_decode, can/canopen.h) in both
 * roles, and its pure helpers. A frame it accepts as one of ours must pack back to
 * the same bytes (the packers are the other end's code). Input: byte 0 the node id,
 * then 14 bytes a frame: id (4, little-endian), length, flags (bit 0 extended, bit 1
 * remote), 8 data bytes. */
#include <string.h>

#include "can/canopen.h"
#include "tests/fuzz/fuzz.h"

static void same(const struct canopen_frame *a, const struct canopen_frame *b, int nbytes)
{
    FUZZ_ASSERT(a->id == b->id && a->len == b->len && !b->eff && !b->rtr);
    FUZZ_ASSERT(!memcmp(a->data, b->data, (size_t)nbytes));
}

static void one(const struct canopen_frame *f, int node, enum canopen_role role)
{
    struct canopen_msg m;
    enum canopen_kind k = canopen_decode(f, node, role, &m);
    FUZZ_ASSERT(k == m.kind && k >= CANOPEN_NMT && k <= CANOPEN_BAD);
    FUZZ_ASSERT((k != CANOPEN_BAD && k != CANOPEN_UNKNOWN) || m.why);
    struct canopen_frame g;
    memset(&g, 0, sizeof g);
    switch (k) {
    case CANOPEN_NMT:
        canopen_nmt_pack(&g, m.u.nmt.cmd, m.u.nmt.node);
        same(f, &g, f->len);
        break;
    case CANOPEN_SYNC:
        canopen_sync_pack(&g, m.u.sync_counter);
        same(f, &g, f->len);
        break;
    case CANOPEN_RPDO:
        FUZZ_ASSERT(role == CANOPEN_ROLE_DRIVE);
        canopen_rpdo_pack(&g, node, &m.u.rpdo);
        same(f, &g, f->len);
        break;
    case CANOPEN_TPDO1:
        canopen_tpdo1_pack(&g, node, &m.u.tpdo1);
        same(f, &g, f->len);
        break;
    case CANOPEN_TPDO2:
        canopen_tpdo2_pack(&g, node, &m.u.tpdo2);
        same(f, &g, f->len);
        break;
    case CANOPEN_HEARTBEAT:
        canopen_heartbeat_pack(&g, node, m.u.state);
        same(f, &g, f->len);
        break;
    case CANOPEN_EMCY:
        /* Bytes 5..7 are reserved (0 when packed) and not checked on decode. */
        canopen_emcy_pack(&g, node, &m.u.emcy);
        same(f, &g, 5);
        break;
    default:
        break;
    }
}

int fuzz_canopen(const uint8_t *data, size_t size)
{
    if (size < 1)
        return 0;
    int node = data[0] % 127 + 1;
    for (size_t off = 1; off + 14 <= size; off += 14) {
        const uint8_t *p = data + off;
        struct canopen_frame f;
        memset(&f, 0, sizeof f);
        f.id =
            (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
        f.id &= 0x1FFFFFFF; /* 29 bits at most, as SocketCAN delivers it */
        f.len = p[4] % 9;
        f.eff = p[5] & 1;
        f.rtr = (p[5] >> 1) & 1;
        memcpy(f.data, p + 6, 8);
        one(&f, node, CANOPEN_ROLE_DRIVE);
        one(&f, node, CANOPEN_ROLE_MASTER);
        /* The helpers on the same bytes. */
        int16_t pm = (int16_t)(p[6] | p[7] << 8);
        FUZZ_ASSERT(canopen_torque_pm_from_v(canopen_torque_v(pm)) == pm);
        uint8_t c = p[8];
        int64_t expect = (int64_t)(p[9] | p[10] << 8 | p[11] << 16) - 1000;
        int64_t cyc = canopen_cycle_of_counter(c, expect);
        if (c >= 1 && c <= CANOPEN_SYNC_OVERFLOW) {
            FUZZ_ASSERT(cyc != INT64_MIN && cyc - expect >= -119 && cyc - expect <= 120);
            if (cyc >= 0)
                FUZZ_ASSERT(canopen_sync_counter(cyc) == c);
        } else
            FUZZ_ASSERT(cyc == INT64_MIN);
        (void)canopen_nmt_next(p[12], p[13]);
    }
    return 0;
}

FUZZ_ENTRY(canopen)
