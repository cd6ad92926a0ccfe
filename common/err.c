#include "common/err.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

int hb_err_set(struct hb_err *e, int code, const char *fmt, ...)
{
    if (e) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(e->msg, sizeof e->msg, fmt, ap);
        va_end(ap);
    }
    return code;
}

int hb_err_prefix(struct hb_err *e, int code, const char *fmt, ...)
{
    if (e) {
        char head[256], old[sizeof e->msg];
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(head, sizeof head, fmt, ap);
        va_end(ap);
        memcpy(old, e->msg, sizeof old);
        snprintf(e->msg, sizeof e->msg, "%.255s: %.760s", head, old);
    }
    return code;
}
