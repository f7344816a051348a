// Arrays of the step's state, each on pages of its own.
//
// A step streams through its arrays by body or by pair, and a core's hardware prefetcher
// runs ahead of each stream. Past an array's end it runs on into whatever malloc put next:
// the next array's first bodies, which in a team are another thread's. Those lines then
// sit in the wrong core's cache, and their owner waits for them at its next writes. On the
// bench scene that cost a team 2-3% of its step (tests/bench/profile.md, 2026-12-22). The
// stream prefetchers do not cross a 4 KiB page: an array that starts a page and has its last
// page to itself keeps the streams of the others off its lines.
#pragma once
#include <cstddef>
#include <new>
#include <vector>

namespace dragsim {

template <class T>
struct PageAligned {
  using value_type = T;
  static constexpr std::size_t kPage = 4096;

  PageAligned() = default;
  template <class U>
  PageAligned(const PageAligned<U>&) noexcept {}

  // The bytes an array of n elements takes: whole pages.
  static std::size_t bytes_for(std::size_t n) { return (n * sizeof(T) + kPage - 1) / kPage * kPage; }

  T* allocate(std::size_t n) {
    if (n > (static_cast<std::size_t>(-1) - kPage) / sizeof(T)) throw std::bad_array_new_length();
    return static_cast<T*>(::operator new(bytes_for(n), std::align_val_t{kPage}));
  }
  void deallocate(T* p, std::size_t) noexcept { ::operator delete(p, std::align_val_t{kPage}); }

  template <class U>
  bool operator==(const PageAligned<U>&) const noexcept { return true; }
  template <class U>
  bool operator!=(const PageAligned<U>&) const noexcept { return false; }
};

// A std::vector whose storage starts a page and is whole pages long.
template <class T>
using PageArray = std::vector<T, PageAligned<T>>;

}  // namespace dragsim
