/* canopen: the CANopen-style frames between the bench (a servo drive, node N) and its
 * motion controller (the CAN master), as plain bytes: pack, classify and unpack, with
 * the scaling of every field. No sockets here (the PF_CAN socket is can/canif.h's;
 * the drive is iod/driver_socketcan.c, the master ctrld/driver_socketcan.c, and both
 * use this module), so the layout is unit-tested on any host (tests/test_canopen.c).
 *
 * The frames (little-endian fields, as CANopen puts them):
 *
 *   id        name       from    len  bytes
 *   0x000     NMT        master  2    [0] command (CANOPEN_NMT_*), [1] node id (0: all)
 *   0x080     SYNC       master  1    [0] counter 1..240 (object 0x1019 = 240)
 *   0x200+N   RPDO1      master  5    [0..1] controlword 0x6040 u16
 *                                     [2..3] target torque 0x6071 i16, per mille of
 *                                            the rated torque (1000 = 10 V = 0.637 Nm)
 *                                     [4]    SYNC counter of the cycle it belongs to
 *                                            (0x2010, manufacturer-specific)
 *   0x180+N   TPDO1      drive   7    [0..3] position actual value 0x6064 i32, motor
 *                                            encoder counts (2^20 per revolution)
 *                                     [4..5] statusword 0x6041 u16
 *                                     [6]    SYNC counter answered (0x2011)
 *   0x280+N   TPDO2      drive   7    [0..3] additional position actual value 0x60E4:01
 *                                            i32, linear-scale counts at [iod] enc_res_m
 *                                     [4..5] feedback flags (HIL_FB_* / HIL_FAULT_*
 *                                            bits of msg/flags.h, 0x2012) u16
 *                                     [6]    SYNC counter answered
 *   0x700+N   heartbeat  drive   1    [0] NMT state (CANOPEN_STATE_*), 0x00 = boot-up
 *   0x080+N   EMCY       drive   8    [0..1] error code u16 (0x7300 sensor, 0 = reset)
 *                                     [2] error register 0x1001, [3..4] feedback flags
 *                                     u16, [5..7] 0
 *
 * Anything else is not a frame of this protocol. A frame whose id is one of ours but
 * whose length, format (extended id, remote request) or values are wrong is
 * CANOPEN_BAD; an id carrying our node number with a function we do not serve (SDO,
 * PDO2..4 of the other direction, ...) is CANOPEN_UNKNOWN; frames of other nodes are
 * CANOPEN_OTHER (normal traffic on a shared bus, not an error).
 *
 * Torque: the command voltage u [V] travels as round(u / 0.01 V) per mille (rated
 * torque Kt * 10 V), so the bus quantises it to 0.01 V (1.0 N at the table with the
 * paper's Kt and lead). canopen_torque_pm_from_v() and canopen_torque_v() use the
 * same division and product as the bench's ADC model with an LSB of 0.01 V, so an
 * 11-bit ADC over +-10.24 V quantises exactly as the bus does.
 *
 * Pure functions, no state; any thread.
 *
 *     struct canopen_frame f;
 *     canopen_rpdo_pack(&f, 1, &(struct canopen_rpdo){CANOPEN_CW_ENABLE_OP,
 *                                                      canopen_torque_pm_from_v(u), c});
 *     struct canopen_msg m;
 *     if (canopen_decode(&f, 1, CANOPEN_ROLE_DRIVE, &m) == CANOPEN_RPDO) ... m.rpdo ...
 */
#ifndef HIL_CAN_CANOPEN_H
#define HIL_CAN_CANOPEN_H

#include <stdbool.h>
#include <stdint.h>

/* One classic CAN frame as this module sees it (the driver converts struct can_frame). */
struct canopen_frame {
    uint32_t id; /* 11-bit identifier (29 bits when eff) */
    uint8_t len; /* data length 0..8 */
    bool eff;    /* extended (29-bit) frame */
    bool rtr;    /* remote transmission request */
    uint8_t data[8];
};

/* COB-ID bases (function codes); add the node id where the table says +N. */
#define CANOPEN_ID_NMT 0x000u
#define CANOPEN_ID_SYNC 0x080u
#define CANOPEN_ID_EMCY 0x080u
#define CANOPEN_ID_TPDO1 0x180u
#define CANOPEN_ID_RPDO1 0x200u
#define CANOPEN_ID_TPDO2 0x280u
#define CANOPEN_ID_HEARTBEAT 0x700u

#define CANOPEN_LEN_NMT 2
#define CANOPEN_LEN_SYNC 1
#define CANOPEN_LEN_RPDO1 5
#define CANOPEN_LEN_TPDO 7
#define CANOPEN_LEN_HEARTBEAT 1
#define CANOPEN_LEN_EMCY 8

/* NMT commands (byte 0 of an NMT frame). */
#define CANOPEN_NMT_START 0x01
#define CANOPEN_NMT_STOP 0x02
#define CANOPEN_NMT_PREOP 0x80
#define CANOPEN_NMT_RESET_NODE 0x81
#define CANOPEN_NMT_RESET_COMM 0x82

/* NMT states as the heartbeat reports them. */
#define CANOPEN_STATE_BOOTUP 0x00
#define CANOPEN_STATE_STOPPED 0x04
#define CANOPEN_STATE_OPERATIONAL 0x05
#define CANOPEN_STATE_PREOP 0x7F

/* Controlword 0x6040 (CiA 402): "enable operation" sets bits 0..3; "shutdown" 0x0006. */
#define CANOPEN_CW_ENABLE_OP 0x000F
#define CANOPEN_CW_SHUTDOWN 0x0006

/* Statusword 0x6041 bits (CiA 402). */
#define CANOPEN_SW_READY 0x0001
#define CANOPEN_SW_SWITCHED_ON 0x0002
#define CANOPEN_SW_OP_ENABLED 0x0004
#define CANOPEN_SW_FAULT 0x0008
#define CANOPEN_SW_VOLTAGE 0x0010
#define CANOPEN_SW_QUICK_STOP 0x0020 /* 1: quick stop not active */
#define CANOPEN_SW_ON_DISABLED 0x0040
#define CANOPEN_SW_WARNING 0x0080
#define CANOPEN_SW_REMOTE 0x0200

/* EMCY error codes (CiA 301). */
#define CANOPEN_EMCY_RESET 0x0000
#define CANOPEN_EMCY_SENSOR 0x7300
#define CANOPEN_ERRREG_GENERIC 0x01

/* The SYNC counter runs 1..240 (CiA 301 object 0x1019). */
#define CANOPEN_SYNC_OVERFLOW 240

/* Torque scaling: volts per per-mille of the rated torque (1000 per mille = 10 V). */
#define CANOPEN_V_PER_PERMILLE 0.01

struct canopen_rpdo {
    uint16_t controlword;
    int16_t torque_pm; /* per mille of the rated torque */
    uint8_t counter;   /* SYNC counter of the cycle */
};

struct canopen_tpdo1 {
    int32_t position; /* motor encoder counts */
    uint16_t statusword;
    uint8_t counter;
};

struct canopen_tpdo2 {
    int32_t scale;  /* linear-scale counts at the interface's resolution */
    uint16_t flags; /* feedback flags */
    uint8_t counter;
};

struct canopen_emcy {
    uint16_t code;
    uint8_t reg;
    uint16_t flags;
};

enum canopen_kind {
    CANOPEN_NMT,
    CANOPEN_SYNC,
    CANOPEN_RPDO,
    CANOPEN_TPDO1,
    CANOPEN_TPDO2,
    CANOPEN_HEARTBEAT,
    CANOPEN_EMCY,
    CANOPEN_OTHER,   /* another node's frame (or an NMT for another node): not ours */
    CANOPEN_UNKNOWN, /* our node number, a function we do not serve */
    CANOPEN_BAD,     /* one of our ids with the wrong length, format or values */
};

/* Which end decodes: the drive takes NMT, SYNC, RPDO1; the master TPDO1/2, heartbeat,
 * EMCY (and SYNC, to see its own SYNC looped back, or another master's). */
enum canopen_role { CANOPEN_ROLE_DRIVE, CANOPEN_ROLE_MASTER };

struct canopen_msg {
    enum canopen_kind kind;
    union {
        struct {
            uint8_t cmd, node;
        } nmt;
        uint8_t sync_counter;
        struct canopen_rpdo rpdo;
        struct canopen_tpdo1 tpdo1;
        struct canopen_tpdo2 tpdo2;
        uint8_t state; /* heartbeat */
        struct canopen_emcy emcy;
    } u;
    const char *why; /* CANOPEN_BAD / CANOPEN_UNKNOWN: a short reason (static text) */
};

void canopen_nmt_pack(struct canopen_frame *f, uint8_t cmd, uint8_t node);
void canopen_sync_pack(struct canopen_frame *f, uint8_t counter);
void canopen_rpdo_pack(struct canopen_frame *f, int node, const struct canopen_rpdo *r);
void canopen_tpdo1_pack(struct canopen_frame *f, int node, const struct canopen_tpdo1 *t);
void canopen_tpdo2_pack(struct canopen_frame *f, int node, const struct canopen_tpdo2 *t);
void canopen_heartbeat_pack(struct canopen_frame *f, int node, uint8_t state);
void canopen_emcy_pack(struct canopen_frame *f, int node, const struct canopen_emcy *m);

/* Classifies f for node (1..127) in role and unpacks it into m. Returns m->kind. */
enum canopen_kind canopen_decode(const struct canopen_frame *f, int node,
                                 enum canopen_role role, struct canopen_msg *m);

/* Torque command: u_v [V] to per mille of the rated torque (round to nearest, clipped
 * to the int16 range; NaN gives 0), and back. */
int16_t canopen_torque_pm_from_v(double u_v);
double canopen_torque_v(int16_t torque_pm);

/* The SYNC counter of servo cycle `cycle` (>= 0): 1..240. */
uint8_t canopen_sync_counter(int64_t cycle);

/* The servo cycle a counter stands for: the one nearest to expected_cycle (-119 ..
 * +120 cycles from it) whose counter it is; negative for a counter from before cycle
 * 0. Returns INT64_MIN for an invalid counter (0 or above 240). */
int64_t canopen_cycle_of_counter(uint8_t counter, int64_t expected_cycle);

/* The NMT state after command cmd in state st (CiA 301 state machine; a reset ends
 * in pre-operational after the boot-up message). Unknown commands leave st. */
uint8_t canopen_nmt_next(uint8_t st, uint8_t cmd);

/* True when the NMT command addressed to `target` (0: all) concerns node. */
bool canopen_nmt_for(uint8_t target, int node);

/* True when a controlword asks for "operation enabled" (bits 0..3 all set, no fault
 * reset or halt bit). */
bool canopen_cw_enables(uint16_t cw);

/* The statusword for a drive in NMT state st whose power stage is enabled or not;
 * warning sets bit 7 (a feedback fault is active). */
uint16_t canopen_statusword(uint8_t st, bool enabled, bool warning);

/* A position in counts (int64) as the int32 of 0x6064/0x60E4 (wraps modulo 2^32; the
 * bench's stroke is far inside) and back (sign-extended). */
int32_t canopen_pos32(int64_t counts);

#endif
