#include "marionette_morph/core/allocator.hpp"

#include <climits>
#ifdef __GLIBC__
#include <malloc.h>
#endif

namespace marionette_morph {

void keepFreedMemoryForReuse() {
#ifdef __GLIBC__
  mallopt(M_MMAP_THRESHOLD, 1 << 30);  // blocks up to 1 GiB from the heap, reused
  mallopt(M_TRIM_THRESHOLD, INT_MAX);
#endif
}

}  // namespace marionette_morph
