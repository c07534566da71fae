/* memset and memcpy: the only library calls the core makes. A hosted build takes them
 * from <string.h>; a freestanding one (the board ports) links its own (ports/common). */
#ifndef VGC_MEM_H
#define VGC_MEM_H

#include <stddef.h>

#if defined(__STDC_HOSTED__) && __STDC_HOSTED__
#include <string.h>
#else
void *memcpy(void *restrict dst, const void *restrict src, size_t n);
void *memset(void *dst, int c, size_t n);
#endif

#endif /* VGC_MEM_H */
