#include "msg/auth.h"

#include <errno.h>
#include <openssl/core_names.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <string.h>

int auth_init(struct auth *a, const uint8_t key[AUTH_KEY_BYTES])
{
    memset(a, 0, sizeof *a);
    EVP_MAC *hmac = EVP_MAC_fetch(NULL, "HMAC", NULL);
    if (!hmac)
        return -EIO;
    EVP_MAC_CTX *c = EVP_MAC_CTX_new(hmac);
    EVP_MAC_free(hmac); /* the context keeps its own reference */
    if (!c)
        return -EIO;
    OSSL_PARAM p[] = {OSSL_PARAM_construct_utf8_string(OSSL_MAC_PARAM_DIGEST, "SHA256", 0),
                      OSSL_PARAM_construct_end()};
    if (!EVP_MAC_init(c, key, AUTH_KEY_BYTES, p)) {
        EVP_MAC_CTX_free(c);
        return -EIO;
    }
    a->mac = c;
    a->ok = true;
    return 0;
}

void auth_free(struct auth *a)
{
    EVP_MAC_CTX_free(a->mac);
    a->mac = NULL;
    a->ok = false;
}

static void put(struct auth_msg *m, const void *p, size_t n)
{
    if (m->over || m->n + n > sizeof m->b) {
        m->over = true;
        return;
    }
    memcpy(m->b + m->n, p, n);
    m->n += n;
}

void auth_begin(struct auth_msg *m, const char *domain)
{
    m->n = 0;
    m->over = false;
    put(m, domain, strlen(domain) + 1);
}

void auth_put_i64(struct auth_msg *m, int64_t v)
{
    uint8_t b[8];
    uint64_t u = (uint64_t)v;
    for (int i = 0; i < 8; i++)
        b[i] = (uint8_t)(u >> (8 * i));
    put(m, b, 8);
}

void auth_put_f64(struct auth_msg *m, double v)
{
    int64_t bits;
    memcpy(&bits, &v, sizeof bits);
    auth_put_i64(m, bits);
}

void auth_put_str(struct auth_msg *m, const char *s)
{
    size_t n = strlen(s);
    uint8_t b[4] = {(uint8_t)n, (uint8_t)(n >> 8), (uint8_t)(n >> 16), (uint8_t)(n >> 24)};
    put(m, b, 4);
    put(m, s, n);
}

int auth_sign(struct auth *a, const struct auth_msg *m, uint8_t mac[AUTH_MAC_BYTES])
{
    memset(mac, 0, AUTH_MAC_BYTES);
    uint8_t full[EVP_MAX_MD_SIZE];
    size_t len = 0;
    /* init with no key: again with the key set at auth_init. */
    if (!a->ok || m->over || !EVP_MAC_init(a->mac, NULL, 0, NULL) ||
        !EVP_MAC_update(a->mac, m->b, m->n) || !EVP_MAC_final(a->mac, full, &len, sizeof full) ||
        len < AUTH_MAC_BYTES)
        return -EIO;
    memcpy(mac, full, AUTH_MAC_BYTES);
    OPENSSL_cleanse(full, sizeof full);
    return 0;
}

bool auth_verify(struct auth *a, const struct auth_msg *m, const uint8_t mac[AUTH_MAC_BYTES])
{
    uint8_t want[AUTH_MAC_BYTES];
    if (auth_sign(a, m, want) < 0)
        return false;
    return CRYPTO_memcmp(want, mac, AUTH_MAC_BYTES) == 0;
}
