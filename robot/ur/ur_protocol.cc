#include "robot/ur/ur_protocol.h"

#include <charconv>
#include <cmath>
#include <cstdio>

#include "robot/net.h"

namespace tongs::robot::ur {

using net::BeReader;
using net::BeWriter;

namespace rtde {

namespace {
struct TypeEntry {
  ValueType type;
  const char* name;
  size_t size;
};
constexpr TypeEntry kTypes[] = {
    {ValueType::kBool, "BOOL", 1},           {ValueType::kUint8, "UINT8", 1},
    {ValueType::kUint32, "UINT32", 4},       {ValueType::kUint64, "UINT64", 8},
    {ValueType::kInt32, "INT32", 4},         {ValueType::kDouble, "DOUBLE", 8},
    {ValueType::kVector3d, "VECTOR3D", 24},  {ValueType::kVector6d, "VECTOR6D", 48},
    {ValueType::kVector6Int32, "VECTOR6INT32", 24},
    {ValueType::kVector6Uint32, "VECTOR6UINT32", 24},
    {ValueType::kNotFound, "NOT_FOUND", 0},  {ValueType::kInUse, "IN_USE", 0},
};

/// "prefix<N>" with N in [lo, hi].
bool Indexed(std::string_view name, std::string_view prefix, int lo, int hi) {
  if (name.substr(0, prefix.size()) != prefix) return false;
  const std::string_view digits = name.substr(prefix.size());
  int v = -1;
  auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
  return ec == std::errc() && ptr == digits.data() + digits.size() && !digits.empty() && v >= lo && v <= hi;
}
}  // namespace

const char* TypeName(ValueType t) {
  for (const auto& e : kTypes)
    if (e.type == t) return e.name;
  return "NOT_FOUND";
}
std::optional<ValueType> ParseTypeName(std::string_view name) {
  for (const auto& e : kTypes)
    if (name == e.name) return e.type;
  return std::nullopt;
}
size_t ValueSize(ValueType t) {
  for (const auto& e : kTypes)
    if (e.type == t) return e.size;
  return 0;
}

ValueType VariableType(std::string_view n, bool input) {
  if (input) {
    if (Indexed(n, "input_int_register_", 0, 47)) return ValueType::kInt32;
    if (Indexed(n, "input_double_register_", 0, 47)) return ValueType::kDouble;
    if (Indexed(n, "input_bit_register_", 64, 127)) return ValueType::kBool;
    if (n == "input_bit_registers0_to_31" || n == "input_bit_registers32_to_63" ||
        n == "speed_slider_mask")
      return ValueType::kUint32;
    if (n == "speed_slider_fraction" || n == "standard_analog_output_0" ||
        n == "standard_analog_output_1")
      return ValueType::kDouble;
    if (n == "standard_digital_output_mask" || n == "standard_digital_output" ||
        n == "configurable_digital_output_mask" || n == "configurable_digital_output" ||
        n == "tool_digital_output_mask" || n == "tool_digital_output" ||
        n == "standard_analog_output_mask" || n == "standard_analog_output_type")
      return ValueType::kUint8;
    if (n == "external_force_torque") return ValueType::kVector6d;
    return ValueType::kNotFound;
  }
  for (std::string_view v6 : {"actual_q", "target_q", "actual_qd", "target_qd", "target_qdd",
                              "actual_current", "target_current", "target_moment",
                              "actual_TCP_pose", "target_TCP_pose", "actual_TCP_speed",
                              "target_TCP_speed", "actual_TCP_force", "tcp_offset",
                              "joint_temperatures", "payload_inertia"})
    if (n == v6) return ValueType::kVector6d;
  for (std::string_view d : {"timestamp", "speed_scaling", "target_speed_fraction", "payload"})
    if (n == d) return ValueType::kDouble;
  for (std::string_view i : {"robot_mode", "safety_mode", "safety_status"})
    if (n == i) return ValueType::kInt32;
  for (std::string_view u : {"runtime_state", "robot_status_bits", "safety_status_bits",
                             "output_bit_registers0_to_31", "output_bit_registers32_to_63"})
    if (n == u) return ValueType::kUint32;
  if (n == "joint_mode") return ValueType::kVector6Int32;
  if (n == "payload_cog") return ValueType::kVector3d;
  if (n == "actual_digital_input_bits" || n == "actual_digital_output_bits") return ValueType::kUint64;
  if (Indexed(n, "output_int_register_", 0, 47)) return ValueType::kInt32;
  if (Indexed(n, "output_double_register_", 0, 47)) return ValueType::kDouble;
  if (Indexed(n, "output_bit_register_", 64, 127)) return ValueType::kBool;
  return ValueType::kNotFound;
}

std::string Encode(Type type, std::string_view payload) {
  BeWriter w;
  w.U16(static_cast<uint16_t>(kHeaderSize + payload.size()));
  w.U8(static_cast<uint8_t>(type));
  w.Str(payload);
  return std::move(w.bytes());
}
std::string EncodeRequestProtocolVersion(uint16_t version) {
  BeWriter w;
  w.U16(version);
  return Encode(Type::kRequestProtocolVersion, w.bytes());
}
std::string EncodeGetUrcontrolVersion() { return Encode(Type::kGetUrcontrolVersion, {}); }
std::string EncodeSetupOutputs(double frequency_hz, const std::vector<std::string>& names,
                               int protocol_version) {
  BeWriter w;
  if (protocol_version >= 2) w.F64(frequency_hz);
  w.Str(JoinNames(names));
  return Encode(Type::kSetupOutputs, w.bytes());
}
std::string EncodeSetupInputs(const std::vector<std::string>& names) {
  return Encode(Type::kSetupInputs, JoinNames(names));
}
std::string EncodeStart() { return Encode(Type::kStart, {}); }
std::string EncodePause() { return Encode(Type::kPause, {}); }
std::string EncodeData(uint8_t recipe_id, std::string_view values) {
  std::string p(1, static_cast<char>(recipe_id));
  p.append(values);
  return Encode(Type::kDataPackage, p);
}

std::vector<std::string> SplitNames(std::string_view csv) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start <= csv.size()) {
    const size_t comma = csv.find(',', start);
    const size_t end = comma == std::string_view::npos ? csv.size() : comma;
    if (end > start) out.emplace_back(csv.substr(start, end - start));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}
std::string JoinNames(const std::vector<std::string>& names) {
  std::string s;
  for (size_t i = 0; i < names.size(); ++i) {
    if (i) s += ',';
    s += names[i];
  }
  return s;
}

RobotStatus Recipe::SetTypes(const std::vector<std::string>& type_names) {
  if (type_names.size() != names.size())
    return MakeRobotError(RobotErrorCode::kProtocol, "recipe reply has ", type_names.size(),
                          " types for ", names.size(), " variables");
  types.clear();
  offsets.clear();
  payload_size = 0;
  for (size_t i = 0; i < names.size(); ++i) {
    const auto t = ParseTypeName(type_names[i]);
    if (!t) return MakeRobotError(RobotErrorCode::kProtocol, "unknown RTDE type '", type_names[i], "'");
    if (*t == ValueType::kNotFound)
      return MakeRobotError(RobotErrorCode::kRefused, "RTDE variable '", names[i], "' NOT_FOUND");
    if (*t == ValueType::kInUse)
      return MakeRobotError(RobotErrorCode::kRefused, "RTDE input '", names[i], "' IN_USE (claimed by another client or fieldbus)");
    types.push_back(*t);
    offsets.push_back(payload_size);
    payload_size += ValueSize(*t);
  }
  return {};
}

int Recipe::Find(std::string_view name) const {
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i);
  return -1;
}

double GetDouble(const Recipe& r, std::string_view v, int i) {
  BeReader rd(v.substr(r.offsets[i]));
  return rd.F64();
}
int64_t GetInt(const Recipe& r, std::string_view v, int i) {
  BeReader rd(v.substr(r.offsets[i]));
  switch (r.types[i]) {
    case ValueType::kBool:
    case ValueType::kUint8: return rd.U8();
    case ValueType::kUint32: return rd.U32();
    case ValueType::kInt32: return rd.I32();
    case ValueType::kUint64: return static_cast<int64_t>(rd.U64());
    case ValueType::kDouble: {
      // The controller names the types: a DOUBLE where Ur5Arm expects an INT32 (robot_mode...)
      // can carry NaN or 1e300, whose cast to int64 is undefined (found by fuzz/, target rtde).
      const double d = rd.F64();
      return d > -9.2e18 && d < 9.2e18 ? static_cast<int64_t>(d) : 0;
    }
    default: return 0;
  }
}
std::array<double, 6> GetVector6d(const Recipe& r, std::string_view v, int i) {
  BeReader rd(v.substr(r.offsets[i]));
  std::array<double, 6> out;
  for (auto& x : out) x = rd.F64();
  return out;
}

RobotResult<std::string> PackInputs(const Recipe& r, const std::vector<double>& values) {
  if (values.size() != r.types.size())
    return MakeRobotError(RobotErrorCode::kInvalidArgument, "input recipe has ", r.types.size(), " fields, got ", values.size(), " values");
  BeWriter w;
  for (size_t i = 0; i < values.size(); ++i) {
    const double x = values[i];
    switch (r.types[i]) {
      case ValueType::kBool: w.U8(x != 0 ? 1 : 0); break;
      case ValueType::kUint8: w.U8(static_cast<uint8_t>(x)); break;
      case ValueType::kUint32: w.U32(static_cast<uint32_t>(x)); break;
      case ValueType::kInt32: w.I32(static_cast<int32_t>(x)); break;
      case ValueType::kUint64: w.U64(static_cast<uint64_t>(x)); break;
      case ValueType::kDouble: w.F64(x); break;
      default:
        return MakeRobotError(RobotErrorCode::kInvalidArgument, "input '", r.names[i], "' has vector type ", TypeName(r.types[i]));
    }
  }
  return std::move(w.bytes());
}

}  // namespace rtde

namespace primary {

std::string EncodeRobotModeData(const RobotModeData& d, size_t length) {
  BeWriter w;
  w.U32(0);
  w.U8(static_cast<uint8_t>(SubType::kRobotModeData));
  w.U64(d.timestamp);
  for (bool b : {d.real_robot_connected, d.real_robot_enabled, d.power_on, d.emergency_stopped,
                 d.protective_stopped, d.program_running, d.program_paused})
    w.U8(b ? 1 : 0);
  w.U8(static_cast<uint8_t>(d.robot_mode));
  w.U8(d.control_mode);
  w.F64(d.target_speed_fraction);
  if (length >= 46) w.F64(d.speed_scaling);
  if (length >= 46) w.F64(d.target_speed_fraction_limit);
  if (length >= 47) w.U8(0);
  // 38-byte (3.0-3.1) form: timestamp .. target_speed_fraction only.
  if (length < 46) w.bytes().resize(38);
  w.PatchU32(0, static_cast<uint32_t>(w.size()));
  return std::move(w.bytes());
}

std::string EncodeJointData(const Joints& q, const Joints& q_target, uint8_t joint_mode) {
  BeWriter w;
  w.U32(0);
  w.U8(static_cast<uint8_t>(SubType::kJointData));
  for (int j = 0; j < 6; ++j) {
    w.F64(q[j]);
    w.F64(q_target[j]);
    w.F64(0.0);   // qd_actual
    w.F32(0.0f);  // I_actual
    w.F32(48.0f);  // V_actual
    w.F32(30.0f);  // T_motor
    w.F32(30.0f);  // T_micro
    w.U8(joint_mode);
  }
  w.PatchU32(0, static_cast<uint32_t>(w.size()));
  return std::move(w.bytes());
}

std::string EncodeCartesianInfo(const std::array<double, 6>& pose) {
  BeWriter w;
  w.U32(0);
  w.U8(static_cast<uint8_t>(SubType::kCartesianInfo));
  for (double v : pose) w.F64(v);
  for (int i = 0; i < 6; ++i) w.F64(0.0);  // TCP offset
  w.PatchU32(0, static_cast<uint32_t>(w.size()));
  return std::move(w.bytes());
}

std::string EncodeRobotState(std::string_view sub) {
  BeWriter w;
  w.U32(static_cast<uint32_t>(5 + sub.size()));
  w.U8(static_cast<uint8_t>(PackageType::kRobotState));
  w.Str(sub);
  return std::move(w.bytes());
}

namespace {
std::string RobotMessage(uint64_t timestamp, MessageType type, std::string_view body) {
  BeWriter w;
  w.U32(0);
  w.U8(static_cast<uint8_t>(PackageType::kRobotMessage));
  w.U64(timestamp);
  w.U8(0xFE);  // source: controller
  w.U8(static_cast<uint8_t>(type));
  w.Str(body);
  w.PatchU32(0, static_cast<uint32_t>(w.size()));
  return std::move(w.bytes());
}
}  // namespace

std::string EncodeVersionMessage(uint64_t timestamp, std::string_view project, uint8_t major,
                                 uint8_t minor, int32_t bugfix, int32_t build) {
  BeWriter w;
  w.U8(static_cast<uint8_t>(project.size()));
  w.Str(project);
  w.U8(major);
  w.U8(minor);
  w.I32(bugfix);
  w.I32(build);
  w.Str("01-01-2026, 00:00:00");
  return RobotMessage(timestamp, MessageType::kVersion, w.bytes());
}

std::string EncodeKeyMessage(uint64_t timestamp, std::string_view title, std::string_view text) {
  BeWriter w;
  w.I32(0);
  w.I32(0);
  w.U8(static_cast<uint8_t>(title.size()));
  w.Str(title);
  w.Str(text);
  return RobotMessage(timestamp, MessageType::kKey, w.bytes());
}

RobotStatus ParsePackage(std::string_view pkg, State& state) {
  BeReader r(pkg);
  const uint32_t len = r.U32();
  const uint8_t type = r.U8();
  if (!r.ok() || len != pkg.size() || len < 5)
    return MakeRobotError(RobotErrorCode::kProtocol, "primary package length ", len, " != ", pkg.size());
  if (type == static_cast<uint8_t>(PackageType::kRobotState)) {
    while (r.remaining() > 0) {
      const size_t start = r.offset();
      const uint32_t sub_len = r.U32();
      const uint8_t sub_type = r.U8();
      if (!r.ok() || sub_len < 5 || sub_len > pkg.size() - start)
        return MakeRobotError(RobotErrorCode::kProtocol, "sub-package length ", sub_len, " overruns its package");
      BeReader s(pkg.data() + start + 5, sub_len - 5);
      if (sub_type == static_cast<uint8_t>(SubType::kRobotModeData) && sub_len >= 38) {
        RobotModeData d;
        d.timestamp = s.U64();
        d.real_robot_connected = s.U8();
        d.real_robot_enabled = s.U8();
        d.power_on = s.U8();
        d.emergency_stopped = s.U8();
        d.protective_stopped = s.U8();
        d.program_running = s.U8();
        d.program_paused = s.U8();
        d.robot_mode = static_cast<int8_t>(s.U8());
        d.control_mode = s.U8();
        d.target_speed_fraction = s.F64();
        if (sub_len >= 46) {
          d.speed_scaling = s.F64();
          d.target_speed_fraction_limit = s.F64();
        }
        state.mode = d;
      } else if (sub_type == static_cast<uint8_t>(SubType::kJointData) && sub_len >= 5 + 6 * 41) {
        Joints q;
        for (int j = 0; j < 6; ++j) {
          q[j] = s.F64();
          s.Skip(41 - 8);
        }
        state.q = q;
      } else if (sub_type == static_cast<uint8_t>(SubType::kCartesianInfo) && sub_len >= 5 + 48) {
        std::array<double, 6> p;
        for (auto& v : p) v = s.F64();
        state.tcp_pose = p;
      } else {
        ++state.skipped_subpackages;
      }
      r.Skip(sub_len - 5);
    }
  } else if (type == static_cast<uint8_t>(PackageType::kRobotMessage)) {
    r.U64();
    r.U8();
    const uint8_t mt = r.U8();
    if (!r.ok()) return MakeRobotError(RobotErrorCode::kProtocol, "truncated robot message");
    if (mt == static_cast<uint8_t>(MessageType::kVersion)) {
      const uint8_t n = r.U8();
      r.Skip(n);
      const int major = r.U8(), minor = r.U8();
      if (!r.ok()) return MakeRobotError(RobotErrorCode::kProtocol, "truncated VERSION message");
      state.version = std::to_string(major) + "." + std::to_string(minor);
    } else if (mt == static_cast<uint8_t>(MessageType::kKey)) {
      r.I32();
      r.I32();
      const uint8_t n = r.U8();
      const std::string_view rest = r.Rest();
      if (!r.ok() || rest.size() < n) return MakeRobotError(RobotErrorCode::kProtocol, "truncated KEY message");
      state.key_messages.push_back(std::string(rest.substr(0, n)) + " " + std::string(rest.substr(n)));
    }
  }
  return {};
}

}  // namespace primary

namespace reverse {

std::string EncodeMessage(const Message& m) {
  BeWriter w;
  w.I32(m.timeout_ms);
  for (double v : m.values) w.I32(static_cast<int32_t>(std::lround(v * kMultJoint)));
  w.I32(static_cast<int32_t>(m.mode));
  return std::move(w.bytes());
}

Message DecodeMessage(const uint8_t* bytes) {
  BeReader r(bytes, kMessageBytes);
  Message m;
  m.timeout_ms = r.I32();
  for (auto& v : m.values) v = r.I32() / kMultJoint;
  m.mode = static_cast<ControlMode>(r.I32());
  return m;
}

std::string ExternalControlScript(const std::string& host, uint16_t port, double step_s,
                                  double lookahead_s, double gain) {
  char buf[2048];
  std::snprintf(buf, sizeof buf,
                "def tongs_external_control():\n"
                "  MULT_jointstate = %.1f\n"
                "  steptime = %.4f\n"
                "  set_tcp(p[0, 0, 0, 0, 0, 0])\n"
                "  socket_open(\"%s\", %u, \"reverse_socket\")\n"
                "  read_timeout = 0\n"
                "  running = True\n"
                "  while running:\n"
                "    params = socket_read_binary_integer(8, \"reverse_socket\", read_timeout)\n"
                "    if params[0] != 8:\n"
                "      textmsg(\"tongs: reverse socket timed out, stopping\")\n"
                "      running = False\n"
                "    else:\n"
                "      read_timeout = params[1] / 1000.0\n"
                "      target = [params[2] / MULT_jointstate, params[3] / MULT_jointstate, "
                "params[4] / MULT_jointstate, params[5] / MULT_jointstate, "
                "params[6] / MULT_jointstate, params[7] / MULT_jointstate]\n"
                "      mode = params[8]\n"
                "      if mode == 1:\n"
                "        servoj(target, t=steptime, lookahead_time=%.3f, gain=%.0f)\n"
                "      elif mode == 2:\n"
                "        speedj(target, 40.0, steptime)\n"
                "      elif mode == -2:\n"
                "        running = False\n"
                "      else:\n"
                "        sync()\n"
                "      end\n"
                "    end\n"
                "  end\n"
                "  stopj(4.0)\n"
                "  socket_close(\"reverse_socket\")\n"
                "end\n",
                kMultJoint, step_s, host.c_str(), static_cast<unsigned>(port), lookahead_s, gain);
  return buf;
}

}  // namespace reverse

namespace script {

namespace {
std::string Vec6(const char* prefix, const std::array<double, 6>& v) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s[%.9f, %.9f, %.9f, %.9f, %.9f, %.9f]", prefix, v[0], v[1],
                v[2], v[3], v[4], v[5]);
  return buf;
}
std::string Program(uint32_t id, const std::string& motion) {
  const std::string ids = std::to_string(id);
  return "def tongs_move_" + ids + "():\n" + "  set_tcp(p[0, 0, 0, 0, 0, 0])\n" +
         "  write_output_integer_register(" + std::to_string(kStartedRegister) + ", " + ids + ")\n" +
         "  " + motion + "\n" + "  write_output_integer_register(" +
         std::to_string(kDoneRegister) + ", " + ids + ")\n" + "end\n";
}
}  // namespace

std::string MoveJProgram(uint32_t id, const Joints& q, double a, double v) {
  char tail[96];
  std::snprintf(tail, sizeof tail, ", a=%.4f, v=%.4f)", a, v);
  return Program(id, "movej(" + Vec6("", q) + tail);
}
std::string MoveLProgram(uint32_t id, const std::array<double, 6>& pose, double a, double v) {
  char tail[96];
  std::snprintf(tail, sizeof tail, ", a=%.4f, v=%.4f)", a, v);
  return Program(id, "movel(" + Vec6("p", pose) + tail);
}
std::string StopProgram(double a) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "def tongs_stop():\n  stopj(%.2f)\nend\n", a);
  return buf;
}

std::array<double, 6> PoseFromIsometry(const Isometry3& T) {
  const Eigen::AngleAxisd aa(T.linear());
  const Vec3 rv = aa.axis() * aa.angle();
  const Vec3 t = T.translation();
  return {t.x(), t.y(), t.z(), rv.x(), rv.y(), rv.z()};
}
Isometry3 IsometryFromPose(const std::array<double, 6>& p) {
  Isometry3 T = Isometry3::Identity();
  const Vec3 rv(p[3], p[4], p[5]);
  const double angle = rv.norm();
  if (angle > 1e-15) T.linear() = Eigen::AngleAxisd(angle, rv / angle).toRotationMatrix();
  T.translation() = Vec3(p[0], p[1], p[2]);
  return T;
}

}  // namespace script
}  // namespace tongs::robot::ur
