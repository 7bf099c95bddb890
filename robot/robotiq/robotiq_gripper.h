// Robotiq 3-Finger (pinch mode, HCR'18's gripper) and 2F-85 over Modbus TCP with libmodbus
// (robot-protocols §9, §10): FC16 writes of the action request at the output base address,
// FC04 reads of the status at the input base address, unit id configurable (3F manual: 2).
// Prerequisite on hardware: a 3F shipped with EtherNet/IP must be re-flashed for Modbus TCP.
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "geometry/config_fields.h"
#include "robot/gripper.h"
#include "robot/robotiq/robotiq_protocol.h"

namespace tongs::robot::robotiq {

inline constexpr EnumEntry<Model> kModelNames[] = {{"3f", Model::k3Finger}, {"2f85", Model::k2F85}};
inline constexpr EnumEntry<Mode3f> kMode3fNames[] = {
    {"basic", Mode3f::kBasic}, {"pinch", Mode3f::kPinch}, {"wide", Mode3f::kWide},
    {"scissor", Mode3f::kScissor}};

struct RobotiqConfig {
  Model model = Model::k3Finger;  ///< gripper model
  std::string host = "192.168.1.11";  ///< gripper IP (3F factory default)
  int port = 502;                 ///< Modbus TCP port
  int unit_id = 2;                ///< Modbus unit id (3F manual: 2; TCP grippers ignore it)
  int output_address = 0;         ///< first output register (TCP: 0; RTU manuals show 1000)
  int input_address = 0;          ///< first input register (TCP: 0; RTU manuals show 2000)
  Mode3f mode = Mode3f::kPinch;   ///< 3F operation mode (paper: pinch)
  int poll_interval_ms = 20;      ///< status poll period [ms]; registers update at 100 Hz
  int response_timeout_ms = 1000;  ///< per-request Modbus response timeout [ms]

  template <class V>
  void VisitFields(V& v) {
    v.Enum("model", model, kModelNames);
    v("host", host);
    v("port", port);
    v("unit_id", unit_id);
    v("output_address", output_address);
    v("input_address", input_address);
    v.Enum("mode", mode, kMode3fNames);
    v("poll_interval_ms", poll_interval_ms);
    v("response_timeout_ms", response_timeout_ms);
  }
  void Validate(std::string_view prefix) const;
};

class RobotiqGripper final : public Gripper {
 public:
  explicit RobotiqGripper(const RobotiqConfig& config);  ///< validates (throws tongs::Error)
  ~RobotiqGripper() override;

  RobotStatus Connect(Millis timeout) override;
  void Disconnect() override;
  RobotStatus Activate(Millis timeout) override;
  RobotResult<GripperStatus> Move(const GripCommand& cmd, Millis timeout) override;
  RobotResult<GripperStatus> Status(Millis timeout) override;
  RobotStatus Halt(Millis timeout) override;

  /// Raw status (all decoded fields) for diagnostics and tests.
  RobotResult<robotiq::Status> RawStatus();
  const RobotiqConfig& config() const { return config_; }

 private:
  RobotStatus ConnectLocked();
  RobotStatus WriteLocked(const Request& r);
  RobotResult<robotiq::Status> ReadLocked();
  RobotError IoFailureLocked(const char* what);
  GripperStatus ToGripperStatus(const robotiq::Status& s) const;

  RobotiqConfig config_;
  std::mutex mu_;
  struct Modbus;
  std::unique_ptr<Modbus> mb_;
  Request last_;
};

}  // namespace tongs::robot::robotiq
