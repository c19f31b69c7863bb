// Damaged stores for tests: the damage matrix of issue 14 (bytes XOR-ed across a shard, shards cut,
// swapped, manifests cut or edited, files unlisted), each applied to a fresh copy of a healthy
// store. Shared by the store tests and the server tests, so both check the same damage.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "skybrick/store/manifest.h"

namespace skybrick::testing {

struct DamageCase {
  std::string label;  // e.g. "xor 16 bytes at 37% (leaf data) of L0/z00000/x0000_y0000.vdb"
  // Store-relative names of which an error must name at least one (a shard, or manifest.json).
  std::vector<std::string> names;
  // Damages the store folder in place.
  std::function<void(const std::string& store)> apply;
  // Whether the damage shows at Store::Open (a manifest or file-list problem) rather than at the
  // first read of the file; a test may accept either, this says what the store does today.
  bool at_open = false;
};

// The damage matrix for `store` (read to pick the files and offsets; not changed): 16 bytes XOR-ed
// at 14 offsets of its largest level-0 shard (the file header, the file metadata holding the
// shard's identity, the grid descriptor, the topology, leaf data through to the last bytes), that
// shard cut to half and to zero, two level-0 shards swapped together with their manifest entries
// (the manifest re-checksummed: a consistent swap), a level-1 shard swapped with its entry into
// another store's slot, the manifest cut to half, its stats and a files entry edited, a files entry
// removed (re-checksummed), and an unlisted file added.
std::vector<DamageCase> DamageMatrix(const std::string& store);

// Copies a store folder (files only) to `to`, which must not exist.
void CopyStore(const std::string& from, const std::string& to);

// Rewrites `store`'s manifest through `edit` of its parsed form and re-serialises it (with a valid
// manifest checksum): the edit of someone who knows the format.
void RewriteManifest(const std::string& store,
                     const std::function<void(Manifest& m)>& edit);

}  // namespace skybrick::testing
