// The brick memory pool: size classes, reuse of freed blocks, pages given back past the limit.
#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "skybrick/store/brick_memory.h"

namespace skybrick {
namespace {

TEST(BrickMemory, when_a_block_is_freed_then_the_next_of_its_class_reuses_it_and_its_bytes_stay) {
  const BrickMemoryStats before = GetBrickMemoryStats();
  void* a = BrickMemoryAllocate(131072);  // a 32^3 float brick
  std::memset(a, 0x5a, 131072);
  BrickMemoryFree(a, 131072);
  // 130000 rounds to the same class (8 steps per doubling: 122880 < 130000 <= 131072).
  void* b = BrickMemoryAllocate(130000);
  EXPECT_EQ(b, a);
  EXPECT_EQ(static_cast<unsigned char*>(b)[129999], 0x5a) << "a reused block is not zeroed again";
  const BrickMemoryStats mid = GetBrickMemoryStats();
  EXPECT_EQ(mid.reused - before.reused, 1);
  EXPECT_EQ(mid.in_use - before.in_use, 131072);
  BrickMemoryFree(b, 130000);
  EXPECT_EQ(GetBrickMemoryStats().in_use, before.in_use);
}

TEST(BrickMemory, when_sizes_differ_by_more_than_a_class_then_blocks_are_not_shared) {
  void* a = BrickMemoryAllocate(143748);  // a 33^3 padded brick: class 147456
  BrickMemoryFree(a, 143748);
  void* b = BrickMemoryAllocate(131072);
  EXPECT_NE(a, b);
  void* c = BrickMemoryAllocate(147456);
  EXPECT_EQ(c, a);
  BrickMemoryFree(b, 131072);
  BrickMemoryFree(c, 147456);
}

// VmSize of this process in kB.
int64_t VmSizeKb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmSize:", 0) == 0) return std::stoll(line.substr(7));
  return -1;
}

TEST(BrickMemory, when_large_blocks_of_odd_sizes_come_and_go_then_no_address_space_is_left_behind) {
  // Above 16 MiB a block is a mapping of its own; its tail used to be trimmed at an address that
  // was not page-aligned (munmap failed: 2 MiB left mapped per block).
  for (int i = 0; i < 3; ++i) BrickMemoryFree(BrickMemoryAllocate((size_t{17} << 20) + 3), (size_t{17} << 20) + 3);
  const int64_t before = VmSizeKb();
  for (int i = 0; i < 50; ++i) {
    const size_t n = (size_t{17} << 20) + 4 * static_cast<size_t>(i) + 3;
    char* p = static_cast<char*>(BrickMemoryAllocate(n));
    p[n - 1] = 1;
    BrickMemoryFree(p, n);
  }
  EXPECT_LE(VmSizeKb() - before, 4096) << "address space grew by " << VmSizeKb() - before << " kB over 50 blocks";
}

TEST(BrickMemory, when_blocks_are_small_or_large_then_they_bypass_the_classes_and_still_work) {
  const BrickMemoryStats before = GetBrickMemoryStats();
  for (size_t n : {size_t{1}, size_t{100}, size_t{16383}, size_t{17} << 20, size_t{40} << 20}) {
    char* p = static_cast<char*>(BrickMemoryAllocate(n));
    ASSERT_NE(p, nullptr);
    EXPECT_EQ(reinterpret_cast<uintptr_t>(p) % 64, 0u);
    p[0] = 1;
    p[n - 1] = 2;
    BrickMemoryFree(p, n);
  }
  EXPECT_EQ(GetBrickMemoryStats().in_use, before.in_use);
  EXPECT_EQ(GetBrickMemoryStats().carved, before.carved);
}

TEST(BrickMemory, when_memory_is_prefaulted_then_new_blocks_are_carved_from_it_before_new_regions) {
  std::atomic<bool> stop{true};
  EXPECT_EQ(PrefaultBrickMemory(int64_t{128} << 20, &stop), 0) << "a stop before the start touches nothing";
  const BrickMemoryStats before = GetBrickMemoryStats();
  EXPECT_EQ(PrefaultBrickMemory((int64_t{128} << 20) + 5), int64_t{128} << 20) << "whole 64 MiB regions only";
  const BrickMemoryStats mid = GetBrickMemoryStats();
  EXPECT_EQ(mid.prefaulted - before.prefaulted, int64_t{128} << 20);
  EXPECT_EQ(mid.reserved - before.reserved, int64_t{128} << 20);
  // 2 MiB blocks of a class never used before: carved from the touched regions, no new address
  // space until they are used up (the current region's rest first, then the two touched ones).
  std::vector<void*> blocks;
  const size_t n = (size_t{2} << 20) + 4096;  // its own class (2 MiB + 1/8)
  for (int i = 0; i < 40; ++i) blocks.push_back(BrickMemoryAllocate(n));
  const BrickMemoryStats after = GetBrickMemoryStats();
  EXPECT_LE(after.reserved - mid.reserved, int64_t{64} << 20) << "new regions while touched ones were left";
  EXPECT_LT(after.prefaulted, mid.prefaulted);
  for (void* b : blocks) {
    static_cast<char*>(b)[0] = 1;
    BrickMemoryFree(b, n);
  }
}

TEST(BrickMemory, when_used_by_a_vector_then_resize_leaves_values_and_assign_fills) {
  BrickValues v;
  v.assign(40000, 2.5f);
  EXPECT_EQ(v[39999], 2.5f);
  v.resize(10);
  v.resize(40000);  // the tail is not zeroed again: whatever was there
  v.assign(40000, -1.f);
  for (float x : v) ASSERT_EQ(x, -1.f);
  BrickValues w = v;
  EXPECT_EQ(w, v);
}

}  // namespace
}  // namespace skybrick
