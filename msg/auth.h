/* auth: messages that cross LCM, told apart from anyone else's.
 *
 * LCM's UDP multicast reaches every process of the host (and, with a TTL above 0, of
 * the network): any local user may publish on a bench's channels. The bench's own
 * segments are its user's (0600), and the clock holds a secret of the run
 * (shm_clock_key, new with every clock). A message that crosses LCM carries an
 * HMAC-SHA256 of its fields under that key, cut to AUTH_MAC_BYTES; the receiver drops
 * one whose MAC does not match (constant-time compare). A message of another run, or
 * a forged one, never matches. A copy of a genuine message is a replay: each kind
 * says what makes one harmless (msg/faultlcm.h: a sequence number that must rise;
 * drv/lcmio.h: the frame each message belongs to).
 *
 * The MAC covers a domain word (which kind of message) and the fields in a fixed
 * little-endian layout (auth_put_*), never the struct's bytes or LCM's encoding, so
 * that a sender in another language can compute it from the document alone.
 *
 *     struct auth a;
 *     auth_init(&a, key);
 *     struct auth_msg m;
 *     auth_begin(&m, "hil.faultcmd.1");
 *     auth_put_i64(&m, seq); auth_put_f64(&m, value);
 *     auth_sign(&a, &m, mac);             // sender
 *     if (!auth_verify(&a, &m, mac)) ...  // receiver
 *     auth_free(&a);
 */
#ifndef HIL_MSG_AUTH_H
#define HIL_MSG_AUTH_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define AUTH_KEY_BYTES 32
#define AUTH_MAC_BYTES 16
#define AUTH_MSG_MAX 192

struct auth {
    void *mac;  /* OpenSSL's EVP_MAC_CTX, keyed once */
    bool ok;
};

/* What one MAC covers: the domain, then the fields, as auth_put_* lays them out. */
struct auth_msg {
    uint8_t b[AUTH_MSG_MAX];
    size_t n;
    bool over; /* more than AUTH_MSG_MAX bytes were put: never verifies */
};

/* Keys a. Returns 0, or -EIO when libcrypto has no HMAC-SHA256 (then nothing signs and
 * nothing verifies). */
int auth_init(struct auth *a, const uint8_t key[AUTH_KEY_BYTES]);
void auth_free(struct auth *a);

void auth_begin(struct auth_msg *m, const char *domain); /* NUL included */
void auth_put_i64(struct auth_msg *m, int64_t v);
void auth_put_f64(struct auth_msg *m, double v);          /* its IEEE-754 bits */
void auth_put_str(struct auth_msg *m, const char *s);     /* length (u32) and bytes */

/* The MAC of m. Returns 0, or -EIO (no key, or m over its size: mac zeroed). */
int auth_sign(struct auth *a, const struct auth_msg *m, uint8_t mac[AUTH_MAC_BYTES]);

/* Whether mac is m's MAC under a's key. */
bool auth_verify(struct auth *a, const struct auth_msg *m, const uint8_t mac[AUTH_MAC_BYTES]);

#endif
