/* msgcmp: are two messages equal? Compared as their LCM encodings, because the C
 * structs have padding bytes whose contents mean nothing. Header-only, for tests. */
#ifndef HIL_TESTS_MSGCMP_H
#define HIL_TESTS_MSGCMP_H

#include <string.h>

#include "msg/msg.h"

static inline int msg_equal(enum hil_msg_kind k, const void *a, const void *b)
{
    unsigned char ea[512], eb[512];
    int na = hil_msg_types[k].encode(ea, sizeof ea, a);
    int nb = hil_msg_types[k].encode(eb, sizeof eb, b);
    return na > 0 && na == nb && !memcmp(ea, eb, (size_t)na);
}

#endif
