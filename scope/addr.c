#include <arpa/inet.h>
#include <ctype.h>
#include <errno.h>
#include <stdbool.h>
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

static void hosts_add(struct scope_hosts *h, const char *name, int port)
{
    snprintf(h->host[h->n++], sizeof h->host[0], "%s:%d", name, port);
    /* A browser leaves HTTP's default port out of Host and Origin. */
    if (port == 80)
        snprintf(h->host[h->n++], sizeof h->host[0], "%s", name);
}

int scope_hosts_for(struct scope_hosts *h, const char *bound, int port)
{
    h->n = 0;
    if (port < 1 || port > 65535 || !scope_is_loopback(bound))
        return -EINVAL;
    /* The address as a browser writes it: inet_ntop's form is the canonical one (RFC
     * 5952 for IPv6), whatever the spelling given to --listen. */
    struct in_addr a4;
    struct in6_addr a6;
    char text[INET6_ADDRSTRLEN + 2], name[INET6_ADDRSTRLEN + 4];
    bool local;
    if (inet_pton(AF_INET, bound, &a4) == 1) {
        inet_ntop(AF_INET, &a4, text, sizeof text);
        snprintf(name, sizeof name, "%s", text);
        local = ntohl(a4.s_addr) == INADDR_LOOPBACK;
    } else if (inet_pton(AF_INET6, bound, &a6) == 1) {
        inet_ntop(AF_INET6, &a6, text, sizeof text);
        snprintf(name, sizeof name, "[%s]", text);
        local = true; /* ::1, the one IPv6 loopback address */
    } else
        return -EINVAL; /* localhost itself: a name, nothing is bound to it */
    hosts_add(h, name, port);
    /* localhost resolves to 127.0.0.1 and ::1 only (/etc/hosts, and browsers resolve it
     * so themselves), so a server on 127.0.0.2 is not reached through it. */
    if (local)
        hosts_add(h, "localhost", port);
    return 0;
}

bool scope_hosts_match(const struct scope_hosts *h, const char *host)
{
    for (int i = 0; i < h->n; i++)
        if (!strcmp(host, h->host[i]))
            return true;
    return false;
}

bool scope_origin_is(const char *origin, const char *host)
{
    static const char scheme[] = "http://";
    return !strncmp(origin, scheme, sizeof scheme - 1) && host[0] &&
           !strcmp(origin + sizeof scheme - 1, host);
}
