// How far this machine's TLB reaches, with the guest's pages small and huge: a pointer chase
// over one cache line per 4 KB page, the pages in a random order, over 4 to 256 MB. The lines
// alone would fit in L2 or L3; past the TLB's reach each access also walks the page tables.
// On this VM the chase is as slow with the region in huge pages (the host most likely backs
// the guest with small pages), which is why huge pages did not make the 971k-grain step any
// faster (tests/bench/profile.md, 2026-12-25, sixth session). bench.sh builds and runs it:
//   g++ -O2 tlb_reach.cpp -o tlb_reach && ./tlb_reach
#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <random>
#include <string>
#include <vector>

namespace {

// ns per access of the chase over `pages` pages, madvised huge or not; `huge_kb` gets the
// process's AnonHugePages afterwards (0 where the kernel gave none).
double chase_ns(std::size_t pages, bool huge, long& huge_kb) {
  constexpr std::size_t kPage = 4096, kHuge = std::size_t{2} << 20;
  const std::size_t bytes = pages * kPage;
  void* mapped = mmap(nullptr, bytes + kHuge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (mapped == MAP_FAILED) return -1.0;
  char* base = reinterpret_cast<char*>((reinterpret_cast<std::uintptr_t>(mapped) + kHuge - 1) & ~(kHuge - 1));
  madvise(base, bytes, huge ? MADV_HUGEPAGE : MADV_NOHUGEPAGE);
  std::memset(base, 1, bytes);
  std::vector<std::size_t> order(pages);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::shuffle(order.begin(), order.end(), std::mt19937_64{1});
  // One line per page, at an offset that varies with the page so the lines spread over the
  // cache's sets.
  auto line = [&](std::size_t k) { return base + order[k] * kPage + (order[k] % 64) * 64; };
  for (std::size_t k = 0; k < pages; ++k) *reinterpret_cast<char**>(line(k)) = line((k + 1) % pages);
  char* p = line(0);
  for (std::size_t k = 0; k < 4 * pages; ++k) p = *reinterpret_cast<char**>(p);
  const std::size_t steps = 10000000;
  const auto t0 = std::chrono::steady_clock::now();
  for (std::size_t k = 0; k < steps; ++k) p = *reinterpret_cast<char**>(p);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  huge_kb = 0;
  if (std::FILE* f = std::fopen("/proc/self/smaps_rollup", "r")) {
    char text[256];
    while (std::fgets(text, sizeof text, f))
      if (std::strncmp(text, "AnonHugePages:", 14) == 0) huge_kb = std::atol(text + 14);
    std::fclose(f);
  }
  if (p == nullptr) std::printf("?");  // keeps the chase
  munmap(mapped, bytes + kHuge);
  return 1e9 * seconds / static_cast<double>(steps);
}

}  // namespace

int main() {
  std::string small = "", huge = "";
  long huge_kb_max = 0;
  for (std::size_t mb : {4, 16, 64, 256}) {
    long kb = 0;
    char text[64];
    std::snprintf(text, sizeof text, "%s%zu MB %.1f", small.empty() ? "" : ", ", mb, chase_ns(mb * 256, false, kb));
    small += text;
    std::snprintf(text, sizeof text, "%s%.1f", huge.empty() ? "" : ", ", chase_ns(mb * 256, true, kb));
    huge += text;
    huge_kb_max = std::max(huge_kb_max, kb);
  }
  std::printf("page-per-line chase, ns per access: small pages %s; huge pages %s (AnonHugePages up to %ld kB)\n",
              small.c_str(), huge.c_str(), huge_kb_max);
  return 0;
}
