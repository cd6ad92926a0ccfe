#include "can/canopen.h"

#include <math.h>
#include <string.h>

static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}

static uint16_t get16(const uint8_t *p)
{
    return (uint16_t)(p[0] | p[1] << 8);
}

static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static void frame(struct canopen_frame *f, uint32_t id, uint8_t len)
{
    memset(f, 0, sizeof *f);
    f->id = id;
    f->len = len;
}

void canopen_nmt_pack(struct canopen_frame *f, uint8_t cmd, uint8_t node)
{
    frame(f, CANOPEN_ID_NMT, CANOPEN_LEN_NMT);
    f->data[0] = cmd;
    f->data[1] = node;
}

void canopen_sync_pack(struct canopen_frame *f, uint8_t counter)
{
    frame(f, CANOPEN_ID_SYNC, CANOPEN_LEN_SYNC);
    f->data[0] = counter;
}

void canopen_rpdo_pack(struct canopen_frame *f, int node, const struct canopen_rpdo *r)
{
    frame(f, CANOPEN_ID_RPDO1 + (uint32_t)node, CANOPEN_LEN_RPDO1);
    put16(f->data, r->controlword);
    put16(f->data + 2, (uint16_t)r->torque_pm);
    f->data[4] = r->counter;
}

void canopen_tpdo1_pack(struct canopen_frame *f, int node, const struct canopen_tpdo1 *t)
{
    frame(f, CANOPEN_ID_TPDO1 + (uint32_t)node, CANOPEN_LEN_TPDO);
    put32(f->data, (uint32_t)t->position);
    put16(f->data + 4, t->statusword);
    f->data[6] = t->counter;
}

void canopen_tpdo2_pack(struct canopen_frame *f, int node, const struct canopen_tpdo2 *t)
{
    frame(f, CANOPEN_ID_TPDO2 + (uint32_t)node, CANOPEN_LEN_TPDO);
    put32(f->data, (uint32_t)t->scale);
    put16(f->data + 4, t->flags);
    f->data[6] = t->counter;
}

void canopen_heartbeat_pack(struct canopen_frame *f, int node, uint8_t state)
{
    frame(f, CANOPEN_ID_HEARTBEAT + (uint32_t)node, CANOPEN_LEN_HEARTBEAT);
    f->data[0] = state;
}

void canopen_emcy_pack(struct canopen_frame *f, int node, const struct canopen_emcy *m)
{
    frame(f, CANOPEN_ID_EMCY + (uint32_t)node, CANOPEN_LEN_EMCY);
    put16(f->data, m->code);
    f->data[2] = m->reg;
    put16(f->data + 3, m->flags);
}

static bool counter_ok(uint8_t c)
{
    return c >= 1 && c <= CANOPEN_SYNC_OVERFLOW;
}

static enum canopen_kind bad(struct canopen_msg *m, enum canopen_kind k, const char *why)
{
    m->kind = k;
    m->why = why;
    return k;
}

static bool nmt_state_ok(uint8_t s)
{
    return s == CANOPEN_STATE_BOOTUP || s == CANOPEN_STATE_STOPPED ||
           s == CANOPEN_STATE_OPERATIONAL || s == CANOPEN_STATE_PREOP;
}

enum canopen_kind canopen_decode(const struct canopen_frame *f, int node,
                                 enum canopen_role role, struct canopen_msg *m)
{
    memset(m, 0, sizeof *m);
    const uint32_t id = f->id;
    const bool ours = (id & 0x7F) == (uint32_t)node && id <= 0x7FF;
    const bool drive = role == CANOPEN_ROLE_DRIVE;
    /* Which of our ids is it? NMT and SYNC are broadcast; the rest carry the node. */
    enum canopen_kind k;
    int want_len;
    if (id == CANOPEN_ID_NMT) {
        k = CANOPEN_NMT, want_len = CANOPEN_LEN_NMT;
    } else if (id == CANOPEN_ID_SYNC) {
        k = CANOPEN_SYNC, want_len = CANOPEN_LEN_SYNC;
    } else if (!ours) {
        /* An extended frame whose low bits look like ours is still not ours. */
        m->kind = CANOPEN_OTHER;
        return m->kind;
    } else if (id == CANOPEN_ID_RPDO1 + (uint32_t)node && drive) {
        k = CANOPEN_RPDO, want_len = CANOPEN_LEN_RPDO1;
    } else if (id == CANOPEN_ID_TPDO1 + (uint32_t)node && !drive) {
        k = CANOPEN_TPDO1, want_len = CANOPEN_LEN_TPDO;
    } else if (id == CANOPEN_ID_TPDO2 + (uint32_t)node && !drive) {
        k = CANOPEN_TPDO2, want_len = CANOPEN_LEN_TPDO;
    } else if (id == CANOPEN_ID_HEARTBEAT + (uint32_t)node && !drive) {
        k = CANOPEN_HEARTBEAT, want_len = CANOPEN_LEN_HEARTBEAT;
    } else if (id == CANOPEN_ID_EMCY + (uint32_t)node && !drive) {
        k = CANOPEN_EMCY, want_len = CANOPEN_LEN_EMCY;
    } else {
        return bad(m, CANOPEN_UNKNOWN, "an id of this node with a function not served here");
    }
    if (f->eff)
        return bad(m, CANOPEN_BAD, "extended (29-bit) frame on a CANopen id");
    if (f->rtr)
        return bad(m, CANOPEN_BAD, "remote request on a CANopen id");
    if (f->len != want_len)
        return bad(m, CANOPEN_BAD, "wrong length");
    const uint8_t *d = f->data;
    switch (k) {
    case CANOPEN_NMT:
        m->u.nmt.cmd = d[0];
        m->u.nmt.node = d[1];
        if (d[1] > 127)
            return bad(m, CANOPEN_BAD, "NMT node id above 127");
        if (!canopen_nmt_for(d[1], node))
            return (m->kind = CANOPEN_OTHER);
        if (d[0] != CANOPEN_NMT_START && d[0] != CANOPEN_NMT_STOP &&
            d[0] != CANOPEN_NMT_PREOP && d[0] != CANOPEN_NMT_RESET_NODE &&
            d[0] != CANOPEN_NMT_RESET_COMM)
            return bad(m, CANOPEN_BAD, "unknown NMT command");
        break;
    case CANOPEN_SYNC:
        m->u.sync_counter = d[0];
        if (!counter_ok(d[0]))
            return bad(m, CANOPEN_BAD, "SYNC counter outside 1..240");
        break;
    case CANOPEN_RPDO:
        m->u.rpdo.controlword = get16(d);
        m->u.rpdo.torque_pm = (int16_t)get16(d + 2);
        m->u.rpdo.counter = d[4];
        if (!counter_ok(d[4]))
            return bad(m, CANOPEN_BAD, "RPDO cycle counter outside 1..240");
        break;
    case CANOPEN_TPDO1:
        m->u.tpdo1.position = (int32_t)get32(d);
        m->u.tpdo1.statusword = get16(d + 4);
        m->u.tpdo1.counter = d[6];
        if (!counter_ok(d[6]))
            return bad(m, CANOPEN_BAD, "TPDO counter outside 1..240");
        break;
    case CANOPEN_TPDO2:
        m->u.tpdo2.scale = (int32_t)get32(d);
        m->u.tpdo2.flags = get16(d + 4);
        m->u.tpdo2.counter = d[6];
        if (!counter_ok(d[6]))
            return bad(m, CANOPEN_BAD, "TPDO counter outside 1..240");
        break;
    case CANOPEN_HEARTBEAT:
        m->u.state = d[0];
        if (!nmt_state_ok(d[0]))
            return bad(m, CANOPEN_BAD, "unknown NMT state in heartbeat");
        break;
    case CANOPEN_EMCY:
        m->u.emcy.code = get16(d);
        m->u.emcy.reg = d[2];
        m->u.emcy.flags = get16(d + 3);
        break;
    default:
        break;
    }
    m->kind = k;
    return k;
}

int16_t canopen_torque_pm_from_v(double u_v)
{
    /* The same division as the ADC model (code = llround(v / lsb)), so that an ADC
     * with an LSB of exactly 0.01 V quantises identically. */
    double q = u_v / CANOPEN_V_PER_PERMILLE;
    if (!(q == q))
        return 0;
    if (q >= 32767)
        return 32767;
    if (q <= -32768)
        return -32768;
    return (int16_t)llround(q);
}

double canopen_torque_v(int16_t torque_pm)
{
    return (double)torque_pm * CANOPEN_V_PER_PERMILLE;
}

uint8_t canopen_sync_counter(int64_t cycle)
{
    int64_t r = cycle % CANOPEN_SYNC_OVERFLOW;
    if (r < 0)
        r += CANOPEN_SYNC_OVERFLOW;
    return (uint8_t)(r + 1);
}

int64_t canopen_cycle_of_counter(uint8_t counter, int64_t expected_cycle)
{
    if (!counter_ok(counter))
        return INT64_MIN;
    const int n = CANOPEN_SYNC_OVERFLOW;
    int64_t d = ((int64_t)counter - canopen_sync_counter(expected_cycle)) % n;
    if (d < 0)
        d += n;
    if (d > n / 2)
        d -= n; /* nearest: -119 .. +120 */
    return expected_cycle + d;
}

uint8_t canopen_nmt_next(uint8_t st, uint8_t cmd)
{
    switch (cmd) {
    case CANOPEN_NMT_START:
        return CANOPEN_STATE_OPERATIONAL;
    case CANOPEN_NMT_STOP:
        return CANOPEN_STATE_STOPPED;
    case CANOPEN_NMT_PREOP:
    case CANOPEN_NMT_RESET_NODE:
    case CANOPEN_NMT_RESET_COMM:
        return CANOPEN_STATE_PREOP;
    }
    return st;
}

bool canopen_nmt_for(uint8_t target, int node)
{
    return target == 0 || target == node;
}

bool canopen_cw_enables(uint16_t cw)
{
    return (cw & 0x008F) == CANOPEN_CW_ENABLE_OP;
}

uint16_t canopen_statusword(uint8_t st, bool enabled, bool warning)
{
    uint16_t sw = CANOPEN_SW_REMOTE | CANOPEN_SW_VOLTAGE;
    if (st != CANOPEN_STATE_OPERATIONAL)
        sw |= CANOPEN_SW_ON_DISABLED;
    else if (enabled)
        sw |= CANOPEN_SW_READY | CANOPEN_SW_SWITCHED_ON | CANOPEN_SW_OP_ENABLED |
              CANOPEN_SW_QUICK_STOP;
    else
        sw |= CANOPEN_SW_READY | CANOPEN_SW_QUICK_STOP;
    if (warning)
        sw |= CANOPEN_SW_WARNING;
    return sw;
}

int32_t canopen_pos32(int64_t counts)
{
    return (int32_t)(uint32_t)(uint64_t)counts;
}
