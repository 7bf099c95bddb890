// UR controller interfaces against the reference's golden bytes and the loopback controller:
// RTDE negotiation / recipes / inputs / reconnect, Dashboard commands and faults, secondary
// stream parsing, and Ur5Arm motion, protective stop, recovery, disconnects and streaming.
#include <gtest/gtest.h>

#include <sys/socket.h>

#include "robot/kinematics.h"
#include "robot/net.h"
#include "robot/ur/dashboard_client.h"
#include "robot/ur/rtde_client.h"
#include "robot/ur/script_client.h"
#include "robot/ur/ur5_arm.h"
#include "robot/ur/ur_protocol.h"
#include "robot/ur/ur_sim.h"
#include "test_util.h"

namespace tongs::robot::ur {
namespace {

using testing_util::Eventually;
using testing_util::Hex;

// ------------------------------------------------------------------- golden bytes (§14)

TEST(UrGolden, RtdeEncoders) {
  EXPECT_EQ(Hex(rtde::EncodeRequestProtocolVersion(2)), "00 05 56 00 02");
  EXPECT_EQ(Hex(rtde::EncodeGetUrcontrolVersion()), "00 03 76");
  EXPECT_EQ(Hex(rtde::EncodeSetupOutputs(125.0, {"timestamp", "actual_q"})),
            "00 1D 4F 40 5F 40 00 00 00 00 00 " + Hex("timestamp,actual_q"));
  EXPECT_EQ(Hex(rtde::EncodeSetupInputs({"input_int_register_24"})), "00 18 49 " + Hex("input_int_register_24"));
  EXPECT_EQ(Hex(rtde::EncodeStart()), "00 03 53");
  rtde::Recipe in;
  in.names = {"input_int_register_24"};
  ASSERT_TRUE(in.SetTypes({"INT32"}));
  in.id = 1;
  auto packed = rtde::PackInputs(in, {7});
  ASSERT_TRUE(packed);
  EXPECT_EQ(Hex(rtde::EncodeData(1, *packed)), "00 08 55 01 00 00 00 07");
}

TEST(UrGolden, PrimaryRobotStateWithRobotModeData) {
  primary::RobotModeData d;
  const std::string pkg = primary::EncodeRobotState(primary::EncodeRobotModeData(d, 47));
  ASSERT_EQ(pkg.size(), 52u);
  EXPECT_EQ(Hex(pkg.substr(0, 10)), "00 00 00 34 10 00 00 00 2F 00");
  EXPECT_EQ(primary::EncodeRobotModeData(d, 46).size(), 46u);
  EXPECT_EQ(primary::EncodeRobotModeData(d, 38).size(), 38u);
  EXPECT_EQ(primary::EncodeJointData(Joints{}, Joints{}).size(), 251u);
  EXPECT_EQ(primary::EncodeCartesianInfo({}).size(), 101u);
}

TEST(UrGolden, ReverseSocketServoJMessage) {
  reverse::Message m;
  m.timeout_ms = 20;
  m.values = {0, -1.57, 1.57, 0, 0, 0};
  m.mode = reverse::ControlMode::kServoJ;
  EXPECT_EQ(Hex(reverse::EncodeMessage(m)),
            "00 00 00 14 00 00 00 00 FF E8 0B 30 00 17 F4 D0 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 01");
  const std::string bytes = reverse::EncodeMessage(m);
  const reverse::Message back = reverse::DecodeMessage(reinterpret_cast<const uint8_t*>(bytes.data()));
  EXPECT_EQ(back.timeout_ms, 20);
  EXPECT_DOUBLE_EQ(back.values[1], -1.57);
  EXPECT_EQ(back.mode, reverse::ControlMode::kServoJ);
}

TEST(UrGolden, PrimaryParserSkipsUnknownAndOverlongSubpackages) {
  primary::RobotModeData d;
  d.robot_mode = 7;
  d.protective_stopped = true;
  std::string mode = primary::EncodeRobotModeData(d, 47);
  // Newer firmware appends fields: an over-long known sub-package is read for its prefix.
  mode += std::string(9, '\x55');
  mode[3] = static_cast<char>(47 + 9);
  const std::string unknown("\x00\x00\x00\x08\x63\x01\x02\x03", 8);
  const Joints q{0.1, -0.2, 0.3, -0.4, 0.5, -0.6};
  const std::string pkg = primary::EncodeRobotState(unknown + mode + primary::EncodeJointData(q, q));
  primary::State s;
  ASSERT_TRUE(primary::ParsePackage(pkg, s));
  ASSERT_TRUE(s.mode.has_value());
  EXPECT_EQ(s.mode->robot_mode, 7);
  EXPECT_TRUE(s.mode->protective_stopped);
  ASSERT_TRUE(s.q.has_value());
  EXPECT_DOUBLE_EQ((*s.q)[5], -0.6);
  EXPECT_EQ(s.skipped_subpackages, 1u);
  // 38-byte (3.0-3.1) form.
  primary::State old;
  ASSERT_TRUE(primary::ParsePackage(primary::EncodeRobotState(primary::EncodeRobotModeData(d, 38)), old));
  EXPECT_EQ(old.mode->robot_mode, 7);
  // Malformed: a sub-package overrunning its package, a wrong outer length.
  std::string bad = pkg;
  bad[5 + 3] = static_cast<char>(0x7F);
  primary::State x;
  EXPECT_FALSE(primary::ParsePackage(bad, x));
  EXPECT_FALSE(primary::ParsePackage(pkg.substr(0, pkg.size() - 1), x));
  // Robot messages: VERSION and KEY.
  ASSERT_TRUE(primary::ParsePackage(primary::EncodeVersionMessage(0, "URControl", 5, 9, 4, 0), x));
  EXPECT_EQ(x.version, "5.9");
  ASSERT_TRUE(primary::ParsePackage(primary::EncodeKeyMessage(0, "PROGRAM_XXX_STARTED", "tongs_move_1"), x));
  EXPECT_EQ(x.key_messages.back(), "PROGRAM_XXX_STARTED tongs_move_1");
  std::string truncated = primary::EncodeKeyMessage(0, "PROGRAM_XXX_STARTED", "");
  truncated.resize(truncated.size() - 5);
  truncated[3] = static_cast<char>(truncated.size());
  EXPECT_FALSE(primary::ParsePackage(truncated, x));
}

TEST(UrGolden, PosesRoundTrip) {
  const Joints q{0.3, -1.1, 1.2, -0.7, 1.4, 0.9};
  const Isometry3 T = ForwardKinematics(q);
  const Isometry3 back = script::IsometryFromPose(script::PoseFromIsometry(T));
  EXPECT_LT((back.matrix() - T.matrix()).norm(), 1e-12);
  const std::string p = script::MoveJProgram(42, q, 1.4, 1.05);
  EXPECT_EQ(p.rfind("def tongs_move_42():\n", 0), 0u);
  EXPECT_NE(p.find("write_output_integer_register(25, 42)"), std::string::npos);
  EXPECT_EQ(p.substr(p.size() - 4), "end\n");
}

// -------------------------------------------------------------- against the simulator

class UrSimTest : public ::testing::Test {
 protected:
  void StartSim(UrSimConfig cfg = {}) {
    cfg.speed_scale = 4.0;
    cfg.unlock_delay_s = 0.3;
    cfg.send_stall_close_ms = 10000;  // a starved reader on a loaded CI host is not a dead one
    sim_ = std::make_unique<UrSim>(cfg);
    ASSERT_TRUE(sim_->Start());
  }
  void SetUp() override { StartSim(); }
  Ur5Config ArmConfig() const {
    Ur5Config c;
    c.host = "127.0.0.1";
    c.dashboard_port = sim_->dashboard_port();
    c.secondary_port = sim_->secondary_port();
    c.rtde_port = sim_->rtde_port();
    c.reverse_port = 0;
    c.keepalive_timeout_ms = 1000;  // loaded CI machine (and TSan): generous watchdog
    c.io_timeout_ms = 5000;
    return c;
  }
  RtdeClientConfig RtdeConfig() const {
    RtdeClientConfig c;
    c.port = sim_->rtde_port();
    return c;
  }
  std::unique_ptr<UrSim> sim_;
};

/// Reads one RTDE package (header + payload) from a raw socket.
std::string ReadRtde(int fd) {
  uint8_t h[3];
  if (!net::RecvExact(fd, h, 3, Millis(10000))) return {};
  std::string p((h[0] << 8 | h[1]) - 3, '\0');
  if (!net::RecvExact(fd, p.data(), p.size(), Millis(10000))) return {};
  return std::string(reinterpret_cast<char*>(h), 3) + p;
}

TEST_F(UrSimTest, RtdeGoldenConversation) {
  auto c = net::Connect("127.0.0.1", sim_->rtde_port(), Millis(5000));
  ASSERT_TRUE(c);
  const int fd = c->fd();
  ASSERT_TRUE(net::SendAll(fd, rtde::EncodeRequestProtocolVersion(2), Millis(5000)));
  EXPECT_EQ(Hex(ReadRtde(fd)), "00 04 56 01");
  ASSERT_TRUE(net::SendAll(fd, rtde::EncodeGetUrcontrolVersion(), Millis(5000)));
  EXPECT_EQ(Hex(ReadRtde(fd)), "00 13 76 00 00 00 05 00 00 00 09 00 00 00 04 00 00 00 00");
  ASSERT_TRUE(net::SendAll(fd, rtde::EncodeSetupOutputs(125.0, {"timestamp", "actual_q"}), Millis(5000)));
  EXPECT_EQ(Hex(ReadRtde(fd)), "00 13 4F 01 " + Hex("DOUBLE,VECTOR6D"));
  ASSERT_TRUE(net::SendAll(fd, rtde::EncodeSetupInputs({"input_int_register_24"}), Millis(5000)));
  EXPECT_EQ(Hex(ReadRtde(fd)), "00 09 49 01 " + Hex("INT32"));
  ASSERT_TRUE(net::SendAll(fd, rtde::EncodeStart(), Millis(5000)));
  EXPECT_EQ(Hex(ReadRtde(fd)), "00 04 53 01");
  const std::string data = ReadRtde(fd);
  ASSERT_EQ(data.size(), 60u);
  EXPECT_EQ(Hex(data.substr(0, 4)), "00 3C 55 01");
  net::BeReader r(std::string_view(data).substr(4 + 8));
  const Joints q0 = UrSimConfig{}.initial_q;
  for (int j = 0; j < 6; ++j) EXPECT_DOUBLE_EQ(r.F64(), q0[j]);
  ASSERT_TRUE(net::SendAll(fd, std::string("\x00\x08\x55\x01\x00\x00\x00\x07", 8), Millis(5000)));
  EXPECT_TRUE(Eventually([&] { return sim_->state().input_int_register_24 == 7; }));
}

TEST_F(UrSimTest, RtdeClientNegotiatesAndStreams) {
  RtdeClientConfig cfg = RtdeConfig();
  cfg.outputs = Ur5RtdeOutputs();
  cfg.inputs = {"input_int_register_24"};
  RtdeClient c(cfg);
  ASSERT_TRUE(c.Connect(Millis(10000)));
  EXPECT_EQ(c.protocol_version(), 2);
  EXPECT_EQ(c.controller_version()[0], 5u);
  EXPECT_DOUBLE_EQ(c.frequency_hz(), 500.0);  // e-Series maximum
  EXPECT_EQ(c.output_recipe().types[1], rtde::ValueType::kVector6d);
  EXPECT_EQ(c.output_recipe().types[3], rtde::ValueType::kInt32);
  auto s1 = c.WaitNewer(0, Millis(10000));
  ASSERT_TRUE(s1);
  auto s2 = c.WaitNewer(s1->sequence, Millis(10000));
  ASSERT_TRUE(s2);
  EXPECT_GT(s2->sequence, s1->sequence);
  EXPECT_GE(rtde::GetDouble(c.output_recipe(), s2->values, 0), rtde::GetDouble(c.output_recipe(), s1->values, 0));
  ASSERT_TRUE(c.SendInputs({1234}, Millis(5000)));
  EXPECT_TRUE(Eventually([&] { return sim_->state().input_int_register_24 == 1234; }));
  // Dropped by the controller: the client notices, and a reconnect is a full handshake.
  sim_->DropConnections();
  EXPECT_TRUE(Eventually([&] { return !c.connected(); }));
  auto dead = c.WaitNewer(~0ull - 1, Millis(100));
  ASSERT_FALSE(dead);
  ASSERT_TRUE(c.Connect(Millis(10000)));
  ASSERT_TRUE(c.WaitNewer(0, Millis(10000)));
  ASSERT_TRUE(c.SendInputs({99}, Millis(5000)));  // the input recipe was re-sent
  EXPECT_TRUE(Eventually([&] { return sim_->state().input_int_register_24 == 99; }));
}

TEST_F(UrSimTest, RtdeFailures) {
  {  // Unknown output name: NOT_FOUND, named.
    RtdeClientConfig cfg = RtdeConfig();
    cfg.outputs = {"timestamp", "no_such_variable"};
    RtdeClient c(cfg);
    auto st = c.Connect(Millis(300));
    ASSERT_FALSE(st);
    EXPECT_NE(st.error().message.find("no_such_variable"), std::string::npos) << st.error().message;
  }
  {  // Input claimed by a fieldbus: IN_USE, named.
    sim_->ClaimInput("input_int_register_30");
    RtdeClientConfig cfg = RtdeConfig();
    cfg.inputs = {"input_int_register_30"};
    RtdeClient c(cfg);
    auto st = c.Connect(Millis(300));
    ASSERT_FALSE(st);
    EXPECT_EQ(st.error().code, RobotErrorCode::kRefused);
    EXPECT_NE(st.error().message.find("IN_USE"), std::string::npos) << st.error().message;
  }
  {  // Two clients cannot own the same input.
    RtdeClientConfig cfg = RtdeConfig();
    cfg.inputs = {"input_int_register_25"};
    RtdeClient a(cfg), b(cfg);
    ASSERT_TRUE(a.Connect(Millis(5000)));
    auto st = b.Connect(Millis(300));
    ASSERT_FALSE(st);
    EXPECT_NE(st.error().message.find("IN_USE"), std::string::npos);
  }
  {  // Frequency beyond the controller's maximum is a configuration error.
    RtdeClientConfig cfg = RtdeConfig();
    cfg.frequency_hz = 1000;
    RtdeClient c(cfg);
    auto st = c.Connect(Millis(5000));
    ASSERT_FALSE(st);
    EXPECT_EQ(st.error().code, RobotErrorCode::kInvalidArgument);
  }
  {  // Connection refused: bounded, clear error.
    net::Listener l;
    ASSERT_TRUE(l.Listen("127.0.0.1", 0));
    const uint16_t port = l.port();
    l.Close();
    RtdeClientConfig cfg = RtdeConfig();
    cfg.port = port;
    RtdeClient c(cfg);
    auto st = c.Connect(Millis(500));
    ASSERT_FALSE(st);
    EXPECT_EQ(st.error().code, RobotErrorCode::kConnection) << st.error().ToString();
  }
}

TEST(UrSimVersions, Cb3AndProtocolV1) {
  UrSimConfig cfg;
  cfg.major_version = 3;
  cfg.minor_version = 14;
  cfg.max_protocol_version = 1;
  UrSim sim(cfg);
  ASSERT_TRUE(sim.Start());
  RtdeClientConfig rc;
  rc.port = sim.rtde_port();
  rc.outputs = {"timestamp", "actual_q", "robot_mode"};
  RtdeClient c(rc);
  ASSERT_TRUE(c.Connect(Millis(10000)));
  EXPECT_EQ(c.protocol_version(), 1);  // fell back from 2
  EXPECT_DOUBLE_EQ(c.frequency_hz(), 125.0);  // CB3 maximum
  auto s = c.WaitNewer(0, Millis(10000));
  ASSERT_TRUE(s);
  EXPECT_EQ(rtde::GetInt(c.output_recipe(), s->values, 2), 7);  // RUNNING
  c.Disconnect();
  rc.frequency_hz = 500;  // over the CB3 limit
  RtdeClient d(rc);
  auto st = d.Connect(Millis(5000));
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, RobotErrorCode::kInvalidArgument);
}

TEST_F(UrSimTest, RtdeServerDropsMalformedAndTruncatedPackages) {
  {  // size field smaller than the header
    auto c = net::Connect("127.0.0.1", sim_->rtde_port(), Millis(5000));
    ASSERT_TRUE(c);
    ASSERT_TRUE(net::SendAll(c->fd(), std::string("\x00\x01\x56", 3), Millis(5000)));
    char b;
    EXPECT_FALSE(net::RecvExact(c->fd(), &b, 1, Millis(10000)));  // closed, not hung
  }
  {  // truncated package: header promises 5 bytes, 4 arrive
    auto c = net::Connect("127.0.0.1", sim_->rtde_port(), Millis(5000));
    ASSERT_TRUE(c);
    ASSERT_TRUE(net::SendAll(c->fd(), std::string("\x00\x05\x56\x00", 4), Millis(5000)));
    char b;
    EXPECT_FALSE(net::RecvExact(c->fd(), &b, 1, Millis(10000)));
  }
  // The server still serves new clients.
  RtdeClient ok(RtdeConfig());
  EXPECT_TRUE(ok.Connect(Millis(10000)));
}

TEST_F(UrSimTest, RtdeClientRejectsTruncatedStream) {
  // A fake controller that negotiates, then sends half a data package and stalls.
  net::Listener l;
  ASSERT_TRUE(l.Listen("127.0.0.1", 0));
  std::thread peer([&] {
    auto c = l.Accept(Millis(10000));
    if (!c) return;
    auto answer = [&](const std::string& pkt) { (void)net::SendAll(c->fd(), pkt, Millis(5000)); };
    for (int i = 0; i < 4; ++i) {
      const std::string req = ReadRtde(c->fd());
      if (req.size() < 3) return;
      switch (req[2]) {
        case 'V': answer(rtde::Encode(rtde::Type::kRequestProtocolVersion, "\x01")); break;
        case 'v': answer(rtde::Encode(rtde::Type::kGetUrcontrolVersion, std::string("\0\0\0\5\0\0\0\x9\0\0\0\4\0\0\0\0", 16))); break;
        case 'O': answer(rtde::Encode(rtde::Type::kSetupOutputs, "\x01" "DOUBLE")); break;
        case 'S': answer(rtde::Encode(rtde::Type::kStart, "\x01")); break;
      }
    }
    answer(std::string("\x00\x0C\x55\x01\x00\x00", 6));  // promises 12 bytes, sends 6
    std::this_thread::sleep_for(Millis(3000));
  });
  RtdeClientConfig cfg;
  cfg.port = l.port();
  cfg.outputs = {"timestamp"};
  cfg.reply_timeout_ms = 500;
  RtdeClient c(cfg);
  ASSERT_TRUE(c.Connect(Millis(5000)));
  EXPECT_TRUE(Eventually([&] { return !c.connected(); }));
  EXPECT_NE(c.last_error().message.find("truncated"), std::string::npos) << c.last_error().ToString();
  peer.join();
}

TEST_F(UrSimTest, DashboardCommands) {
  DashboardClient d;
  ASSERT_TRUE(d.Connect("127.0.0.1", sim_->dashboard_port(), Millis(5000)));
  auto r = d.Command("robotmode", Millis(5000));
  ASSERT_TRUE(r);
  EXPECT_EQ(*r, "Robotmode: RUNNING");  // the reference's dashboard exchange
  auto m = d.GetSafetyMode(Millis(5000));
  ASSERT_TRUE(m);
  EXPECT_EQ(*m, SafetyMode::kNormal);
  EXPECT_EQ(*d.Command("get loaded program", Millis(5000)), "Loaded program: tongs.urp");
  ASSERT_TRUE(d.Play(Millis(5000)));
  EXPECT_EQ(*d.Command("programState", Millis(5000)), "PLAYING tongs.urp");
  EXPECT_EQ(*d.Command("running", Millis(5000)), "Program running: true");
  ASSERT_TRUE(d.Stop(Millis(5000)));
  EXPECT_EQ(*d.Command("ROBOTMODE", Millis(5000)), "Robotmode: RUNNING");  // case-insensitive
  EXPECT_EQ(d.Command("get robot model", Millis(5000)).value(), "UR5");
  EXPECT_EQ(d.Command("PolyscopeVersion", Millis(5000)).value().rfind("URSoftware 5.9", 0), 0u);
  EXPECT_EQ(*d.Command("fly", Millis(5000)), "could not understand: 'fly'");
  // Unlock without a protective stop is harmless.
  EXPECT_TRUE(d.UnlockProtectiveStop(Millis(5000)));
  // Protective stop: refused within the 5 s rule (0.3 s here), then released.
  sim_->InjectProtectiveStop();
  EXPECT_EQ(d.Command("unlock protective stop", Millis(5000)).value().rfind("Cannot unlock protective stop", 0), 0u);
  EXPECT_EQ(d.Command("play", Millis(5000)).value(), "Failed to execute: play");
  ASSERT_TRUE(d.UnlockProtectiveStop(Millis(10000)));
  EXPECT_EQ(*d.GetSafetyMode(Millis(5000)), SafetyMode::kNormal);
  EXPECT_EQ(*d.Command("quit", Millis(5000)), "Disconnected");
}

TEST_F(UrSimTest, DashboardFramingAndStall) {
  auto c = net::Connect("127.0.0.1", sim_->dashboard_port(), Millis(5000));
  ASSERT_TRUE(c);
  net::LineReader lr;
  EXPECT_EQ(*lr.ReadLine(c->fd(), Millis(5000)), "Connected: Universal Robots Dashboard Server");
  // Two commands in one segment, one command split across segments.
  ASSERT_TRUE(net::SendAll(c->fd(), "robotmode\nsafetymode\nrobot", Millis(5000)));
  EXPECT_EQ(*lr.ReadLine(c->fd(), Millis(5000)), "Robotmode: RUNNING");
  EXPECT_EQ(*lr.ReadLine(c->fd(), Millis(5000)), "Safetymode: NORMAL");
  std::this_thread::sleep_for(Millis(100));
  ASSERT_TRUE(net::SendAll(c->fd(), "mode\n", Millis(5000)));
  EXPECT_EQ(*lr.ReadLine(c->fd(), Millis(5000)), "Robotmode: RUNNING");
  // Stalled server: the client times out with a clear error and drops the connection.
  DashboardClient d;
  ASSERT_TRUE(d.Connect("127.0.0.1", sim_->dashboard_port(), Millis(5000)));
  sim_->SetDashboardStall(true);
  auto r = d.Command("robotmode", Millis(300));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, RobotErrorCode::kTimeout);
  EXPECT_FALSE(d.connected());
  sim_->SetDashboardStall(false);
  ASSERT_TRUE(d.Connect("127.0.0.1", sim_->dashboard_port(), Millis(5000)));
  EXPECT_TRUE(d.GetRobotMode(Millis(5000)));
  // Banner missing (a non-Dashboard peer): protocol error, not a hang.
  net::Listener l;
  ASSERT_TRUE(l.Listen("127.0.0.1", 0));
  std::thread peer([&] {
    auto s = l.Accept(Millis(5000));
    if (s) (void)net::SendAll(s->fd(), "HTTP/1.0 400 Bad Request\n", Millis(1000));
    std::this_thread::sleep_for(Millis(200));
  });
  DashboardClient bad;
  auto st = bad.Connect("127.0.0.1", l.port(), Millis(5000));
  peer.join();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, RobotErrorCode::kProtocol);
}

TEST(UrSimPower, PowerOnAndBrakeReleaseSequence) {
  UrSimConfig cfg;
  cfg.start_running = false;
  UrSim sim(cfg);
  ASSERT_TRUE(sim.Start());
  DashboardClient d;
  ASSERT_TRUE(d.Connect("127.0.0.1", sim.dashboard_port(), Millis(5000)));
  EXPECT_EQ(*d.GetRobotMode(Millis(5000)), RobotMode::kPowerOff);
  EXPECT_EQ(d.Command("play", Millis(5000)).value(), "Failed to execute: play");
  ASSERT_TRUE(d.PowerOn(Millis(20000)));
  EXPECT_EQ(*d.GetRobotMode(Millis(5000)), RobotMode::kIdle);
  ASSERT_TRUE(d.BrakeRelease(Millis(20000)));
  EXPECT_EQ(*d.GetRobotMode(Millis(5000)), RobotMode::kRunning);
  // Ur5Arm::Connect powers up by itself.
  sim.Stop();
  UrSim sim2(cfg);
  ASSERT_TRUE(sim2.Start());
  Ur5Config ac;
  ac.dashboard_port = sim2.dashboard_port();
  ac.secondary_port = sim2.secondary_port();
  ac.rtde_port = sim2.rtde_port();
  Ur5Arm arm(ac);
  auto connected = arm.Connect(Millis(30000));
  ASSERT_TRUE(connected) << connected.error().ToString();
  EXPECT_EQ(sim2.state().robot_mode, RobotMode::kRunning);
}

TEST_F(UrSimTest, SecondaryStreamIsParsed) {
  ScriptClient s;
  ASSERT_TRUE(s.Connect("127.0.0.1", sim_->secondary_port(), Millis(5000)));
  ASSERT_TRUE(Eventually([&] { return s.state().q.has_value() && s.state().mode.has_value(); }));
  const primary::State st = s.state();
  EXPECT_EQ(st.version, "5.9");
  EXPECT_EQ(st.mode->robot_mode, 7);
  EXPECT_GT(st.skipped_subpackages, 0u);  // the simulator's unknown sub-package
  for (int j = 0; j < 6; ++j) EXPECT_DOUBLE_EQ((*st.q)[j], UrSimConfig{}.initial_q[j]);
  // A script with an unknown statement is rejected by the controller (runtime exception).
  ASSERT_TRUE(s.Send("def bad():\n  launch_rockets()\nend\n", Millis(5000)));
  EXPECT_TRUE(Eventually([&] { return !sim_->state().last_script_error.empty(); }));
  EXPECT_FALSE(sim_->state().program_running);
}

// ------------------------------------------------------------------------------ Ur5Arm

TEST_F(UrSimTest, ArmMoveJAndMoveL) {
  Ur5Arm arm(ArmConfig());
  ASSERT_TRUE(arm.Connect(Millis(10000)));
  auto s0 = arm.State(Millis(5000));
  ASSERT_TRUE(s0);
  EXPECT_EQ(s0->robot_mode, RobotMode::kRunning);
  EXPECT_EQ(s0->safety_mode, SafetyMode::kNormal);
  EXPECT_LT((s0->T_base_flange.matrix() - ForwardKinematics(s0->q).matrix()).norm(), 1e-9);
  const Joints target{0.2, -1.4, 1.3, -1.5, -1.6, 0.3};
  MotionLimits lim;
  ASSERT_TRUE(arm.MoveJ(target, lim, Millis(30000)));
  const UrSimState st = sim_->state();
  for (int j = 0; j < 6; ++j) EXPECT_NEAR(st.q[j], target[j], 1e-9);
  // Straight line to a pose 5 cm lower.
  Isometry3 T = ForwardKinematics(target);
  T.translation().z() -= 0.05;
  ASSERT_TRUE(arm.MoveL(T, lim, Millis(30000)));
  auto s1 = arm.State(Millis(5000));
  ASSERT_TRUE(s1);
  EXPECT_LT((s1->T_base_flange.translation() - T.translation()).norm(), 1e-6);
  EXPECT_LT((s1->T_base_flange.linear() - T.linear()).norm(), 1e-6);
  // Bad arguments fail before anything is sent.
  lim.joint_speed_rad_s = 10;
  auto bad = arm.MoveJ(target, lim, Millis(1000));
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, RobotErrorCode::kInvalidArgument);
  Joints nan = target;
  nan[2] = std::nan("");
  EXPECT_EQ(arm.MoveJ(nan, MotionLimits{}, Millis(1000)).error().code, RobotErrorCode::kInvalidArgument);
}

TEST_F(UrSimTest, ArmProtectiveStopMidMoveThenRecovery) {
  Ur5Arm arm(ArmConfig());
  ASSERT_TRUE(arm.Connect(Millis(10000)));
  sim_->ArmFaultOnMotion(SimFault::kProtectiveStop, 1, 0.5);
  const Joints target{0.8, -1.2, 1.0, -1.5, -1.6, 0.3};
  auto r = arm.MoveJ(target, MotionLimits{}, Millis(30000));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, RobotErrorCode::kProtectiveStop) << r.error().ToString();
  EXPECT_FALSE(sim_->state().program_running);
  EXPECT_EQ(sim_->state().safety_mode, SafetyMode::kProtectiveStop);
  // Further motion is refused until recovery.
  EXPECT_EQ(arm.MoveJ(target, MotionLimits{}, Millis(5000)).error().code, RobotErrorCode::kProtectiveStop);
  ASSERT_TRUE(arm.RecoverProtectiveStop(Millis(20000)));
  EXPECT_EQ(sim_->state().safety_mode, SafetyMode::kNormal);
  ASSERT_TRUE(arm.MoveJ(target, MotionLimits{}, Millis(30000)));
}

TEST_F(UrSimTest, ArmDisconnectMidMoveAndReconnect) {
  Ur5Arm arm(ArmConfig());
  ASSERT_TRUE(arm.Connect(Millis(10000)));
  sim_->ArmFaultOnMotion(SimFault::kDisconnect, 1, 0.3);
  const Joints target{-0.5, -1.4, 1.3, -1.5, -1.6, 0.3};
  auto r = arm.MoveJ(target, MotionLimits{}, Millis(30000));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, RobotErrorCode::kConnection) << r.error().ToString();
  // Stop reconnects (with backoff) and halts the arm.
  EXPECT_TRUE(arm.Stop(Millis(20000)));
  EXPECT_FALSE(sim_->state().program_running);
  // The next motion reconnects every channel by itself.
  auto again = arm.MoveJ(target, MotionLimits{}, Millis(30000));
  ASSERT_TRUE(again) << again.error().ToString();
}

TEST(UrArm, ConnectionRefusedIsBoundedAndClear) {
  net::Listener l;
  ASSERT_TRUE(l.Listen("127.0.0.1", 0));
  const int port = l.port();
  l.Close();
  Ur5Config c;
  c.dashboard_port = c.secondary_port = c.rtde_port = port;
  Ur5Arm arm(c);
  auto st = arm.Connect(Millis(1000));
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, RobotErrorCode::kConnection) << st.error().ToString();
  EXPECT_FALSE(arm.State(Millis(300)));
  EXPECT_FALSE(arm.MoveJ(Joints{}, MotionLimits{}, Millis(300)));
  EXPECT_THROW(Ur5Arm(Ur5Config{.host = ""}), Error);
}

TEST_F(UrSimTest, ArmStreamingServoJ) {
  Ur5Arm arm(ArmConfig());
  ASSERT_TRUE(arm.Connect(Millis(10000)));
  ASSERT_TRUE(arm.StartStreaming(StreamMode::kServoJ, Millis(10000)));
  EXPECT_TRUE(Eventually([&] { return sim_->state().external_control; }));
  // A program while streaming would replace External Control: refused.
  EXPECT_EQ(arm.MoveJ(Joints{}, MotionLimits{}, Millis(1000)).error().code, RobotErrorCode::kRefused);
  Joints target = UrSimConfig{}.initial_q;
  target[0] += 0.2;
  target[5] -= 0.1;
  ASSERT_TRUE(arm.StreamTarget(target));
  EXPECT_TRUE(Eventually([&] {
    const auto q = sim_->state().q;
    return std::abs(q[0] - target[0]) < 1e-5 && std::abs(q[5] - target[5]) < 1e-5;
  }));
  ASSERT_TRUE(arm.StopStreaming(Millis(5000)));
  EXPECT_TRUE(Eventually([&] { return !sim_->state().program_running; }));
  EXPECT_EQ(sim_->state().watchdog_trips, 0u);
  // Motion programs work again after streaming.
  ASSERT_TRUE(arm.MoveJ(UrSimConfig{}.initial_q, MotionLimits{}, Millis(30000)));
}

TEST_F(UrSimTest, ReverseSocketWatchdogStopsTheArm) {
  // Play the PC's side by hand: send the program, accept the robot, send one message with a
  // 200 ms keepalive, then go silent. The robot must stop and halt (stopj + exit).
  net::Listener l;
  ASSERT_TRUE(l.Listen("127.0.0.1", 0));
  ScriptClient s;
  ASSERT_TRUE(s.Connect("127.0.0.1", sim_->secondary_port(), Millis(5000)));
  ASSERT_TRUE(s.Send(reverse::ExternalControlScript("127.0.0.1", l.port(), 0.008, 0.1, 300), Millis(5000)));
  auto robot = l.Accept(Millis(10000));
  ASSERT_TRUE(robot);
  reverse::Message m;
  m.timeout_ms = 200;
  m.values = UrSimConfig{}.initial_q;
  m.mode = reverse::ControlMode::kServoJ;
  ASSERT_TRUE(net::SendAll(robot->fd(), reverse::EncodeMessage(m), Millis(5000)));
  EXPECT_TRUE(Eventually([&] { return sim_->state().watchdog_trips == 1; }));
  EXPECT_FALSE(sim_->state().program_running);
  char b;
  EXPECT_FALSE(net::RecvExact(robot->fd(), &b, 1, Millis(10000)));  // the robot hung up
}

}  // namespace
}  // namespace tongs::robot::ur
