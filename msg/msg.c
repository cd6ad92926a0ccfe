#include "msg/msg.h"

#include <string.h>

/* Each type has a tick first, so rings and logs can read it without knowing the type. */
_Static_assert(offsetof(hil_cmd_t, tick) == 0, "tick first");
_Static_assert(offsetof(hil_drive_t, tick) == 0, "tick first");
_Static_assert(offsetof(hil_state_t, tick) == 0, "tick first");
_Static_assert(offsetof(hil_fb_t, tick) == 0, "tick first");
_Static_assert(offsetof(hil_ctrl_t, tick) == 0, "tick first");
_Static_assert(offsetof(hil_event_t, tick) == 0, "tick first");
_Static_assert(offsetof(hil_bench_t, tick) == 0, "tick first");

#define WRAP(T)                                                                                \
    static int T##_enc(void *buf, int maxlen, const void *m)                                   \
    {                                                                                          \
        return hil_##T##_t_encode(buf, 0, maxlen, m);                                          \
    }                                                                                          \
    static int T##_dec(const void *buf, int len, void *m)                                      \
    {                                                                                          \
        return hil_##T##_t_decode(buf, 0, len, m) < 0 ? -1 : 0;                                \
    }                                                                                          \
    static int T##_size(const void *m)                                                         \
    {                                                                                          \
        return hil_##T##_t_encoded_size(m);                                                    \
    }

WRAP(cmd)
WRAP(drive)
WRAP(state)
WRAP(fb)
WRAP(ctrl)
WRAP(event)
WRAP(bench)

#define TYPE(K, T) {K, #T, sizeof(hil_##T##_t), T##_enc, T##_dec, T##_size}

const struct hil_msg_type hil_msg_types[HIL_MSG_N] = {
    TYPE(HIL_MSG_CMD, cmd),   TYPE(HIL_MSG_DRIVE, drive), TYPE(HIL_MSG_STATE, state),
    TYPE(HIL_MSG_FB, fb),     TYPE(HIL_MSG_CTRL, ctrl),   TYPE(HIL_MSG_EVENT, event),
    TYPE(HIL_MSG_BENCH, bench),
};

const struct hil_msg_type *hil_msg_by_channel(const char *name)
{
    for (int i = 0; i < HIL_MSG_N; i++)
        if (!strcmp(hil_msg_types[i].channel, name))
            return &hil_msg_types[i];
    return NULL;
}

void hil_msg_strcpy(int8_t *dst, size_t dstlen, const char *src)
{
    size_t n = strlen(src);
    if (n >= dstlen)
        n = dstlen - 1;
    memcpy(dst, src, n);
    memset(dst + n, 0, dstlen - n);
}

hil_event_t hil_event_make(int64_t k, int code, bool on, double value, const char *source,
                           const char *text)
{
    hil_event_t ev = {0};
    ev.tick = k;
    ev.code = code;
    ev.on = on;
    ev.value = value;
    hil_msg_strcpy(ev.source, sizeof ev.source, source);
    hil_msg_strcpy(ev.text, sizeof ev.text, text);
    return ev;
}
