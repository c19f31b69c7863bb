// Parsing the sizes and numbers users type.
#pragma once

#include <cstdint>
#include <string>

#include "skybrick/core/status.h"

namespace skybrick {

// "1048576", "512MiB", "1GiB", "10MB", "2.5GB" (KiB/MiB/GiB/TiB are powers of 1024, KB/MB/GB/TB of
// 1000; a bare "K/M/G" is not accepted, to avoid guessing). Errors: InvalidArgument quoting the text
// for garbage, negatives, fractions of a byte and values above 2^62.
Result<int64_t> ParseSize(const std::string& text);

// A strict integer / floating-point parse of the whole string. Errors quote `what` and the text.
Result<int64_t> ParseInt(const std::string& text, const std::string& what);
Result<double> ParseDouble(const std::string& text, const std::string& what);

// "1.5 GiB" style, for people.
std::string FormatBytes(double bytes);

}  // namespace skybrick
