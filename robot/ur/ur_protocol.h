// Pure encoders / decoders of the UR controller wire formats (robot-protocols §3, §5, §7), shared
// by the UR5 client (robot/ur/ur5_arm.h) and the loopback controller (robot/ur/ur_sim.h), and
// held to the reference's golden bytes in tests/robot/protocol_golden_test.cc. Everything on
// the wire is big-endian.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "robot/arm.h"
#include "robot/robot_error.h"

namespace tongs::robot::ur {

// ---------------------------------------------------------------------------------------- RTDE
namespace rtde {

/// Package types (robot-protocols §5.1): ASCII letters.
enum class Type : uint8_t {
  kRequestProtocolVersion = 'V', kGetUrcontrolVersion = 'v', kTextMessage = 'M',
  kSetupOutputs = 'O', kSetupInputs = 'I', kStart = 'S', kPause = 'P', kDataPackage = 'U',
};

enum class ValueType : uint8_t {
  kBool, kUint8, kUint32, kUint64, kInt32, kDouble, kVector3d, kVector6d, kVector6Int32,
  kVector6Uint32, kNotFound, kInUse,
};
const char* TypeName(ValueType t);                     ///< "VECTOR6D"
std::optional<ValueType> ParseTypeName(std::string_view name);
size_t ValueSize(ValueType t);                         ///< wire bytes; 0 for NOT_FOUND / IN_USE
/// The controller's variable table (§5.3) for outputs or inputs; NOT_FOUND for unknown names.
ValueType VariableType(std::string_view name, bool input);

constexpr size_t kHeaderSize = 3;  ///< uint16 size (including the header) + uint8 type
constexpr size_t kMaxPackage = 65535;

/// One package: header + payload.
std::string Encode(Type type, std::string_view payload);
std::string EncodeRequestProtocolVersion(uint16_t version);
std::string EncodeGetUrcontrolVersion();
/// v2: double frequency + names; v1 (frequency ignored): names only.
std::string EncodeSetupOutputs(double frequency_hz, const std::vector<std::string>& names,
                               int protocol_version = 2);
std::string EncodeSetupInputs(const std::vector<std::string>& names);
std::string EncodeStart();
std::string EncodePause();
/// U package: recipe id + already packed values.
std::string EncodeData(uint8_t recipe_id, std::string_view values);

std::vector<std::string> SplitNames(std::string_view csv);
std::string JoinNames(const std::vector<std::string>& names);

/// A negotiated recipe: id, names and their wire types; offsets index the packed values.
struct Recipe {
  uint8_t id = 0;
  std::vector<std::string> names;
  std::vector<ValueType> types;
  std::vector<size_t> offsets;
  size_t payload_size = 0;  ///< bytes of packed values (without the recipe id)
  /// Builds types/offsets from a setup reply's type list; kProtocol / kRefused on NOT_FOUND,
  /// IN_USE (the message names the variable) or a count mismatch.
  RobotStatus SetTypes(const std::vector<std::string>& type_names);
  /// Index of a variable, or -1.
  int Find(std::string_view name) const;
};

/// Reads the packed value of field `index` out of a data payload (after the recipe id).
double GetDouble(const Recipe& r, std::string_view values, int index);
int64_t GetInt(const Recipe& r, std::string_view values, int index);  ///< INT32/UINT*/BOOL
std::array<double, 6> GetVector6d(const Recipe& r, std::string_view values, int index);

/// Packs scalar input values (converted to each field's type; BOOL: != 0) input values in recipe order; kInvalidArgument on count mismatch or vector types.
RobotResult<std::string> PackInputs(const Recipe& r, const std::vector<double>& values);

}  // namespace rtde

// ------------------------------------------------------------------ primary / secondary (30002)
namespace primary {

enum class PackageType : uint8_t { kRobotState = 16, kRobotMessage = 20, kProgramState = 25 };
enum class SubType : uint8_t {
  kRobotModeData = 0, kJointData = 1, kToolData = 2, kMasterboardData = 3, kCartesianInfo = 4,
};
enum class MessageType : uint8_t { kText = 0, kVersion = 3, kSafetyMode = 5, kErrorCode = 6, kKey = 7, kRuntimeException = 10 };

struct RobotModeData {
  uint64_t timestamp = 0;
  bool real_robot_connected = false, real_robot_enabled = false, power_on = false,
       emergency_stopped = false, protective_stopped = false, program_running = false,
       program_paused = false;
  int8_t robot_mode = 0;
  uint8_t control_mode = 0;
  double target_speed_fraction = 1, speed_scaling = 1, target_speed_fraction_limit = 1;
};

/// What a client keeps from a stream of packages; unknown packages and sub-packages are skipped
/// by length, over-long known sub-packages are read for their known prefix.
struct State {
  std::optional<RobotModeData> mode;
  std::optional<Joints> q;
  std::optional<std::array<double, 6>> tcp_pose;  ///< x y z rx ry rz
  std::optional<std::string> version;             ///< "5.9" from a VERSION message
  std::vector<std::string> key_messages;          ///< "PROGRAM_XXX_STARTED tongs_move"
  size_t skipped_subpackages = 0;
};

/// Encodes a ROBOT_MODE_DATA sub-package in the 38 / 46 / 47-byte form (§3.3).
std::string EncodeRobotModeData(const RobotModeData& d, size_t length = 47);
std::string EncodeJointData(const Joints& q, const Joints& q_target, uint8_t joint_mode = 253);
std::string EncodeCartesianInfo(const std::array<double, 6>& pose);
/// Wraps sub-packages in a ROBOT_STATE package (int32 length including the 5-byte header).
std::string EncodeRobotState(std::string_view subpackages);
/// A ROBOT_MESSAGE package: VERSION, KEY or TEXT.
std::string EncodeVersionMessage(uint64_t timestamp, std::string_view project, uint8_t major,
                                 uint8_t minor, int32_t bugfix, int32_t build);
std::string EncodeKeyMessage(uint64_t timestamp, std::string_view title, std::string_view text);

/// Parses one whole package (length prefix included) into `state`. kProtocol on a malformed
/// package (length field inconsistent, sub-package overrunning its package).
RobotStatus ParsePackage(std::string_view package, State& state);

}  // namespace primary

// ---------------------------------------------------------- external control: reverse socket
namespace reverse {

constexpr double kMultJoint = 1e6;  ///< joint values are sent as int32(value * 1e6)
enum class ControlMode : int32_t {
  kStopped = -2, kUninitialized = -1, kIdle = 0, kServoJ = 1, kSpeedJ = 2,
};
constexpr size_t kMessageBytes = 32;  ///< 8 x int32

struct Message {
  int32_t timeout_ms = 20;  ///< read timeout for the robot's *next* read (keepalive budget)
  std::array<double, 6> values{};
  ControlMode mode = ControlMode::kIdle;
};
std::string EncodeMessage(const Message& m);
Message DecodeMessage(const uint8_t* bytes);  ///< 32 bytes

/// The URScript external-control program (§7.1): opens the reverse socket back to the PC at
/// host:port, reads 8 x int32 per cycle with the keepalive timeout of the previous message, runs
/// servoj / speedj each cycle, and on a read timeout or STOPPED does stopj(4.0) and exits.
std::string ExternalControlScript(const std::string& pc_host, uint16_t port, double step_s,
                                  double servo_lookahead_s, double servo_gain);

}  // namespace reverse

// ------------------------------------------------------------------------------- URScript
namespace script {

/// Output int registers the motion programs write (upper range, robot-protocols §5.3 / §15).
constexpr int kStartedRegister = 24;
constexpr int kDoneRegister = 25;

/// `def tongs_move_<id>(): ... movej(...) ... end`: writes `id` into the started register,
/// moves, then writes `id` into the done register (the client watches it over RTDE).
std::string MoveJProgram(uint32_t id, const Joints& q, double a_rad_s2, double v_rad_s);
std::string MoveLProgram(uint32_t id, const std::array<double, 6>& pose, double a_m_s2,
                         double v_m_s);
std::string StopProgram(double a_rad_s2 = 4.0);

/// Pose as URScript p[x, y, z, rx, ry, rz] and back (rotation vector = axis * angle).
std::array<double, 6> PoseFromIsometry(const Isometry3& T);
Isometry3 IsometryFromPose(const std::array<double, 6>& p);

}  // namespace script

}  // namespace tongs::robot::ur
