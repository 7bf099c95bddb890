// RTDE client (TCP 30004, robot-protocols §5): protocol negotiation (v2, falling back to v1),
// controller version (CB3 -> 125 Hz max, e-Series -> 500 Hz), output recipe, input recipe, start;
// then an always-on reader thread keeps only the latest output package (§15: RTDE must be read
// continuously). Reconnect() redoes the whole handshake (URCL #320: recipes must be re-sent),
// with exponential backoff, bounded by the caller's timeout.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "robot/net.h"
#include "robot/ur/ur_protocol.h"

namespace tongs::robot::ur {

struct RtdeClientConfig {
  std::string host = "127.0.0.1";
  int port = 30004;
  double frequency_hz = 0;  ///< 0: the controller's maximum (125 CB3 / 500 e-Series) [Hz]
  std::vector<std::string> outputs{"timestamp", "actual_q"};
  std::vector<std::string> inputs;  ///< empty: no input recipe
  int reply_timeout_ms = 2000;      ///< per handshake reply [ms]
  int backoff_initial_ms = 50;      ///< first reconnect delay [ms], doubled each try
  int backoff_max_ms = 1000;        ///< reconnect delay cap [ms]
};

/// One output package: the raw packed values of the output recipe.
struct RtdeSample {
  std::string values;   ///< packed values (without the recipe id)
  uint64_t sequence = 0;  ///< increments per package received
};

class RtdeClient {
 public:
  explicit RtdeClient(RtdeClientConfig config) : config_(std::move(config)) {}
  ~RtdeClient() { Disconnect(); }

  /// Full handshake and start, retried with backoff until `timeout`.
  RobotStatus Connect(Millis timeout);
  /// Sends pause (best effort), stops the reader and closes.
  void Disconnect();
  /// True while the reader thread receives packages.
  bool connected() const { return alive_.load(); }

  int protocol_version() const { return protocol_version_; }
  std::array<uint32_t, 4> controller_version() const { return version_; }
  double frequency_hz() const { return frequency_hz_; }
  const rtde::Recipe& output_recipe() const { return output_; }
  const rtde::Recipe& input_recipe() const { return input_; }
  /// Error that ended the reader (after connected() turned false).
  RobotError last_error() const;

  /// Waits for a package newer than `after_sequence` (0: any) and returns it.
  RobotResult<RtdeSample> WaitNewer(uint64_t after_sequence, Millis timeout);
  /// Sends the input recipe's values (scalars, in recipe order).
  RobotStatus SendInputs(const std::vector<double>& values, Millis timeout);

 private:
  RobotStatus Handshake(Millis timeout);
  RobotResult<std::pair<rtde::Type, std::string>> ReadPackage(Millis timeout);
  RobotResult<std::string> Request(const std::string& packet, rtde::Type reply, Millis timeout);
  void ReaderLoop();

  RtdeClientConfig config_;
  net::Socket socket_;
  std::mutex send_mu_;  ///< serialises writes (inputs vs pause)
  std::thread reader_;
  std::atomic<bool> alive_{false}, stop_{false};
  int protocol_version_ = 0;
  std::array<uint32_t, 4> version_{};
  double frequency_hz_ = 0;
  rtde::Recipe output_, input_;

  mutable std::mutex mu_;
  std::condition_variable cv_;
  RtdeSample latest_;
  RobotError error_;
};

}  // namespace tongs::robot::ur
