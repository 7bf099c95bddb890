// Deadlines (DESIGN.md "Real time"): the point in time by which a plan() call must return.
// Kept in geometry/ so that the long preprocessing loops can stop at one too; engine/deadline.h
// adds the stage timers.
#pragma once

#include <chrono>
#include <limits>

namespace tongs {

using Clock = std::chrono::steady_clock;

/// A point in time by which plan() must return. Stages check it between chunks of work and
/// return the best result so far, flagged partial.
class Deadline {
 public:
  static Deadline Never() { return Deadline(Clock::time_point::max()); }
  static Deadline In(double ms) {
    return Deadline(Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(ms)));
  }
  static Deadline At(Clock::time_point t) { return Deadline(t); }
  bool Expired() const { return at_ != Clock::time_point::max() && Clock::now() >= at_; }
  bool never() const { return at_ == Clock::time_point::max(); }
  Clock::time_point at() const { return at_; }
  /// Milliseconds left (negative once expired; +inf for Never).
  double RemainingMs() const {
    if (never()) return std::numeric_limits<double>::infinity();
    return std::chrono::duration<double, std::milli>(at_ - Clock::now()).count();
  }

 private:
  explicit Deadline(Clock::time_point at) : at_(at) {}
  Clock::time_point at_;
};

}  // namespace tongs
