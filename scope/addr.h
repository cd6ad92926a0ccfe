/* addr: what hil scope's --listen means, and which hosts are loopback (pure logic;
 * scope/server.c binds and checks Host headers with it).
 *
 *     char host[128]; int port;
 *     scope_parse_listen("8080", host, sizeof host, &port);   // "127.0.0.1", 8080
 *     scope_is_loopback("127.example.com");                   // false: a name, not 127/8
 */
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

#endif
