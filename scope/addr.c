#include <arpa/inet.h>
#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scope/addr.h"

int scope_parse_listen(const char *listen, char *host, size_t hostlen, int *port)
{
    const char *colon;
    const char *p = listen;
    host[0] = 0;
    if (p[0] == '[') {
        const char *close = strchr(p, ']');
        if (!close || close[1] != ':' || (size_t)(close - p - 1) >= hostlen)
            return -EINVAL;
        memcpy(host, p + 1, (size_t)(close - p - 1));
        host[close - p - 1] = 0;
        colon = close + 1;
    } else if ((colon = strrchr(p, ':'))) {
        if ((size_t)(colon - p) >= hostlen || memchr(p, ':', (size_t)(colon - p)))
            return -EINVAL; /* a bare IPv6 address needs brackets */
        memcpy(host, p, (size_t)(colon - p));
        host[colon - p] = 0;
    } else {
        snprintf(host, hostlen, "127.0.0.1"); /* a port alone: loopback */
        colon = p - 1;
    }
    const char *ps = colon + 1;
    if (!*ps)
        return -EINVAL;
    for (const char *q = ps; *q; q++)
        if (!isdigit((unsigned char)*q))
            return -EINVAL;
    long v = strtol(ps, NULL, 10);
    if (v < 0 || v > 65535)
        return -EINVAL;
    *port = (int)v;
    if (!strcmp(host, "0.0.0.0") || !strcmp(host, "::") || !strcmp(host, "*"))
        host[0] = 0;
    return 0;
}

bool scope_is_loopback(const char *host)
{
    /* An address, not a name that starts like one: 127.example.com is a site. */
    struct in_addr a4;
    if (inet_pton(AF_INET, host, &a4) == 1)
        return (ntohl(a4.s_addr) >> 24) == 127;
    return !strcmp(host, "::1") || !strcmp(host, "localhost");
}
