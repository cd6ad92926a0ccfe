/* addr: what hil scope's --listen means, which hosts are loopback, and which Host and
 * Origin headers name the server (pure logic; scope/server.c binds and checks the
 * headers of every request with it).
 *
 *     char host[128]; int port;
 *     scope_parse_listen("8080", host, sizeof host, &port);   // "127.0.0.1", 8080
 *     scope_is_loopback("127.example.com");                   // false: a name, not 127/8
 *     struct scope_hosts h;
 *     scope_hosts_for(&h, "127.0.0.1", 8080);                 // 127.0.0.1:8080, localhost:8080
 *     scope_hosts_match(&h, "127.0.0.1:8080@evil.com");       // false
 *     scope_origin_is("https://127.0.0.1:8080", "127.0.0.1:8080");   // false: not our scheme
 *
 * The headers are compared byte for byte with the forms a browser sends, which are
 * canonical: a browser writes the host in lower case, an IPv4 address in dotted decimal,
 * an IPv6 one in brackets in its shortest form, the port in decimal and not at all
 * where it is HTTP's default, 80. Anything else (a user name, a trailing dot, a second
 * port, an empty one, upper case) does not come from a browser that loaded our page, so
 * it is refused rather than parsed. */
#ifndef HIL_SCOPE_ADDR_H
#define HIL_SCOPE_ADDR_H

#include <stdbool.h>
#include <stddef.h>

/* Parses PORT (loopback), HOST:PORT or [IPV6]:PORT into host (empty: every address, for
 * "", 0.0.0.0, :: and *) and port (0..65535; 0: any free one). Returns 0 or -EINVAL (a
 * bare IPv6 address without brackets, no port, a port out of range). */
int scope_parse_listen(const char *listen, char *host, size_t hostlen, int *port);

/* Whether host is a loopback address: an IPv4 address in 127.0.0.0/8, ::1 or
 * localhost. A name that only starts like one (127.example.com) is not. */
bool scope_is_loopback(const char *host);

#define SCOPE_HOSTS_MAX 4

/* The Host headers that name a server listening on one loopback address. */
struct scope_hosts {
    char host[SCOPE_HOSTS_MAX][64];
    int n;
};

/* Fills h for a server listening on the loopback address bound (an IPv4 address in
 * 127.0.0.0/8 or ::1) at port (1..65535): the address as a browser writes it, with
 * ":port", and localhost:port where localhost resolves to it (127.0.0.1, ::1); each also
 * without the port where port is 80. Returns 0, or -EINVAL (bound not a loopback
 * address, port out of range). */
int scope_hosts_for(struct scope_hosts *h, const char *bound, int port);

/* Whether host (a request's Host header) is one of h, byte for byte. */
bool scope_hosts_match(const struct scope_hosts *h, const char *host);

/* Whether origin (a WebSocket request's Origin header) is a page of this server, which
 * speaks plain HTTP: "http://" and then exactly host (the request's Host header), no
 * path, no other scheme. */
bool scope_origin_is(const char *origin, const char *host);

#endif
