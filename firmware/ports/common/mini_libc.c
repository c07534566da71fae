/* The two library functions the core calls, for freestanding links (-nostdlib): the
 * board ports link no C library. Byte loops: small, and fast enough for frames of at
 * most 136 bytes. GCC may also emit calls to them for struct copies and zeroing. */
#include <stddef.h>
#include <stdint.h>

void *memcpy(void *restrict dst, const void *restrict src, size_t n);
void *memset(void *dst, int c, size_t n);

void *memcpy(void *restrict dst, const void *restrict src, size_t n) {
    uint8_t *d = dst;
    const uint8_t *s = src;
    while (n--) {
        *d++ = *s++;
    }
    return dst;
}

void *memset(void *dst, int c, size_t n) {
    /* volatile: a loop that stores bytes is what GCC turns into a call to memset */
    volatile uint8_t *d = dst;
    while (n--) {
        *d++ = (uint8_t)c;
    }
    return dst;
}
