// Shared plumbing of the fuzz check functions (not part of the fuzz API).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <type_traits>

#include "fuzz/targets.h"
#include "geometry/error.h"

namespace tongs::fuzz::detail {

/// Writes the bytes to a per-process scratch file named `name` (in /dev/shm when it exists) and
/// returns its path: the readers take paths, as the CLI hands them.
std::string ScratchFile(std::string_view name, const uint8_t* data, size_t size);

/// The accepted failure of a file reader: tongs::Error with kIo or kInvalidInput.
void ExpectInputError(std::string_view target, const Error& e);

/// Runs `body`; a tongs::Error is checked with ExpectInputError, any other exception is a finding.
/// Returns true when body() returned normally (or returned true, for a bool body).
template <class F>
bool GuardReader(std::string_view target, F&& body) {
  try {
    if constexpr (std::is_same_v<decltype(body()), bool>) {
      return body();
    } else {
      body();
      return true;
    }
  } catch (const Error& e) {
    ExpectInputError(target, e);
    if (std::getenv("TONGS_FUZZ_VERBOSE"))
      std::fprintf(stderr, "%.*s: rejected: %s\n", static_cast<int>(target.size()), target.data(), e.what());
  } catch (const std::exception& e) {
    Finding(target, std::string("unexpected exception: ") + e.what());
  } catch (...) {
    Finding(target, "unexpected non-std exception");
  }
  return false;
}

}  // namespace tongs::fuzz::detail
