// Robotiq 3F / 2F: register packing against the reference's golden bytes, the bytes libmodbus
// actually sends, and activation / close / status / faults against the loopback Modbus server.
#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <thread>
#include <vector>

#include "robot/net.h"
#include "robot/robotiq/robotiq_gripper.h"
#include "robot/robotiq/robotiq_protocol.h"
#include "robot/robotiq/robotiq_sim.h"
#include "test_util.h"

namespace tongs::robot::robotiq {
namespace {

using testing_util::Hex;
std::string Bytes(std::initializer_list<int> v) {
  std::string s;
  for (int x : v) s.push_back(static_cast<char>(x));
  return s;
}

TEST(RobotiqGolden, ActivateAdu) {
  // robot-protocols §9.5 / §14: FC16 at 0x0000, 3 registers, register0 = 0x0100 (rACT = 1).
  Request r;
  r.act = true;
  const Registers8 regs = PackRegisters(EncodeRequest(Model::k3Finger, r));
  EXPECT_EQ(regs[0], 0x0100);
  EXPECT_EQ(Hex(ModbusWriteMultipleAdu(0x339A, 2, 0, regs.data(), 3)),
            "33 9A 00 00 00 0D 02 10 00 00 00 03 06 01 00 00 00 00 00");
}

TEST(RobotiqGolden, CloseBasicFullSpeedForce) {
  Request r;
  r.act = r.gto = true;
  r.position = 0xFF;
  r.speed = 0xFF;
  r.force = 0xFF;
  const Registers8 regs = PackRegisters(EncodeRequest(Model::k3Finger, r));
  EXPECT_EQ(regs[0], 0x0900);
  EXPECT_EQ(regs[1], 0x00FF);
  EXPECT_EQ(regs[2], 0xFFFF);
  // Pinch mode sets rMOD = 1 (bits 1-2): 0x0B.
  r.mode = Mode3f::kPinch;
  EXPECT_EQ(PackRegisters(EncodeRequest(Model::k3Finger, r))[0], 0x0B00);
}

TEST(RobotiqGolden, StatusBytes) {
  // 0xF9: gACT 1, gMOD 0, gGTO 1, gIMC 3, gSTA 3 ("all fingers at target").
  Bytes16 b{};
  b[0] = 0xF9;
  Status s = DecodeStatus(Model::k3Finger, b);
  EXPECT_TRUE(s.act);
  EXPECT_EQ(s.mode, 0);
  EXPECT_TRUE(s.gto);
  EXPECT_EQ(s.imc, 3);
  EXPECT_EQ(s.sta, 3);
  EXPECT_TRUE(s.activated());
  EXPECT_EQ(EncodeStatus(Model::k3Finger, s)[0], 0xF9);
  b[0] = 0x11;  // activating
  s = DecodeStatus(Model::k3Finger, b);
  EXPECT_TRUE(s.act);
  EXPECT_EQ(s.imc, 1);
  EXPECT_FALSE(s.activated());
  b[0] = 0x31;  // activated
  EXPECT_TRUE(DecodeStatus(Model::k3Finger, b).activated());
  // Byte packing: lower-numbered byte in the high half of the register.
  Bytes16 in{};
  in[0] = 0x31;
  in[1] = 0xAB;
  EXPECT_EQ(PackRegisters(in)[0], 0x31AB);
  EXPECT_EQ(UnpackRegisters(PackRegisters(in)), in);
  // Poll-status request ADU: FC04 at 0x0000, count 1.
  EXPECT_EQ(Hex(ModbusReadInputAdu(0x339A, 2, 0, 1)), "33 9A 00 00 00 06 02 04 00 00 00 01");
}

TEST(RobotiqGolden, TwoFingerMapAndFaults) {
  Request r;
  r.act = r.gto = true;
  r.position = 0x80;
  r.speed = 0x40;
  r.force = 0x20;
  const Bytes16 b = EncodeRequest(Model::k2F85, r);
  EXPECT_EQ(b[0], 0x09);
  EXPECT_EQ(b[3], 0x80);
  EXPECT_EQ(b[4], 0x40);
  EXPECT_EQ(b[5], 0x20);
  Bytes16 st{};
  st[0] = 0x01 | 0x08 | (3 << 4) | (2 << 6);  // act, gto, gSTA 3, gOBJ 2
  st[2] = 0xA5;                              // kFLT 0xA, gFLT 0x5
  const Status s = DecodeStatus(Model::k2F85, st);
  EXPECT_TRUE(s.activated());
  EXPECT_EQ(s.detect[0], 2);
  EXPECT_EQ(s.fault, 0x05);
  EXPECT_TRUE(IsPriorityFault(Model::k2F85, 0x05));
  EXPECT_FALSE(IsPriorityFault(Model::k3Finger, 0x0D));
  const RobotError e = FaultError(Model::k3Finger, 0x0D);
  EXPECT_EQ(e.code, RobotErrorCode::kGripperFault);
  EXPECT_NE(e.message.find("0x0D activation fault"), std::string::npos);
  EXPECT_NE(FaultError(Model::k2F85, 0x0E).message.find("overcurrent"), std::string::npos);
}

// A raw Modbus TCP peer that records what libmodbus sends and answers like a 3F.
TEST(RobotiqGolden, LibmodbusSendsTheReferenceBytes) {
  net::Listener listener;
  ASSERT_TRUE(listener.Listen("127.0.0.1", 0));
  std::vector<std::string> requests;
  std::thread peer([&] {
    auto c = listener.Accept(Millis(10000));
    if (!c) return;
    for (int i = 0; i < 64; ++i) {
      uint8_t mbap[7];
      if (!net::RecvExact(c->fd(), mbap, 7, Millis(5000))) return;
      const size_t len = (mbap[4] << 8) | mbap[5];
      std::string pdu(len - 1, '\0');
      if (!net::RecvExact(c->fd(), pdu.data(), pdu.size(), Millis(5000))) return;
      requests.push_back(std::string(reinterpret_cast<char*>(mbap), 7) + pdu);
      std::string reply(reinterpret_cast<char*>(mbap), 7);
      const uint8_t fc = static_cast<uint8_t>(pdu[0]);
      if (fc == 0x10) {
        reply += pdu.substr(0, 5);  // echo address + count
        reply[5] = 6;
      } else {
        // Status: reset (all zero) while rACT = 0, then 0x31 (activated) afterwards.
        const bool activated = requests.size() >= 3;
        reply += Bytes({0x04, 16, activated ? 0x31 : 0x00, 0});
        reply += std::string(14, '\0');
        reply[5] = static_cast<char>(3 + 16);
      }
      if (!net::SendAll(c->fd(), reply, Millis(5000))) return;
    }
  });
  RobotiqConfig cfg;
  cfg.host = "127.0.0.1";
  cfg.port = listener.port();
  cfg.mode = Mode3f::kBasic;
  RobotiqGripper g(cfg);
  ASSERT_TRUE(g.Connect(Millis(5000)));
  const auto st = g.Activate(Millis(10000));
  EXPECT_TRUE(st) << st.error().ToString();
  g.Disconnect();
  peer.join();
  // [0] reset FC16, [1] FC04 poll, [2] activate FC16, ...
  ASSERT_GE(requests.size(), 3u);
  std::string act = requests[2];
  ASSERT_EQ(act.size(), 19u);
  act[0] = 0x33;  // libmodbus numbers transactions itself; the reference's example uses 0x339A
  act[1] = static_cast<char>(0x9A);
  EXPECT_EQ(Hex(act), "33 9A 00 00 00 0D 02 10 00 00 00 03 06 01 00 00 00 00 00");
  std::string reset = requests[0];
  EXPECT_EQ(Hex(reset.substr(2)), "00 00 00 0D 02 10 00 00 00 03 06 00 00 00 00 00 00");
  EXPECT_EQ(Hex(requests[1].substr(2)), "00 00 00 06 02 04 00 00 00 08");
}

class RobotiqSimTest : public ::testing::TestWithParam<Model> {
 protected:
  void SetUp() override {
    RobotiqSimConfig sc;
    sc.model = GetParam();
    sc.activation_time_s = 0.2;
    sc.object_position = 150;
    sim_ = std::make_unique<RobotiqSim>(sc);
    ASSERT_TRUE(sim_->Start());
    RobotiqConfig cfg;
    cfg.model = GetParam();
    cfg.host = "127.0.0.1";
    cfg.port = sim_->port();
    cfg.unit_id = GetParam() == Model::k3Finger ? 2 : 9;
    cfg.response_timeout_ms = 2000;
    gripper_ = std::make_unique<RobotiqGripper>(cfg);
    ASSERT_TRUE(gripper_->Connect(Millis(5000)));
  }
  std::unique_ptr<RobotiqSim> sim_;
  std::unique_ptr<RobotiqGripper> gripper_;
};

TEST_P(RobotiqSimTest, ActivateCloseOnObjectOpen) {
  // Not activated: a move is refused with a clear error.
  auto early = gripper_->Close(1.0, 1.0, Millis(5000));
  ASSERT_FALSE(early);
  EXPECT_EQ(early.error().code, RobotErrorCode::kNotReady);

  ASSERT_TRUE(gripper_->Activate(Millis(20000)));
  auto raw = gripper_->RawStatus();
  ASSERT_TRUE(raw);
  EXPECT_TRUE(raw->activated());
  if (GetParam() == Model::k3Finger) {
    EXPECT_EQ(raw->mode, 1);  // pinch
  }

  auto closed = gripper_->Close(1.0, 1.0, Millis(20000));
  ASSERT_TRUE(closed) << closed.error().ToString();
  EXPECT_TRUE(closed->object_detected());
  EXPECT_EQ(closed->object, ObjectStatus::kContactClosing);
  EXPECT_NEAR(closed->position, 150 / 255.0, 1.5 / 255);
  EXPECT_NEAR(closed->requested, 1.0, 1e-9);

  auto opened = gripper_->Open(1.0, 0.5, Millis(20000));
  ASSERT_TRUE(opened) << opened.error().ToString();
  EXPECT_FALSE(opened->object_detected());
  EXPECT_EQ(opened->object, ObjectStatus::kAtRequest);
  EXPECT_NEAR(opened->position, 0.0, 1e-9);

  // Nothing between the fingers: closing reaches the request, no object.
  sim_->SetObjectPosition(-1);
  auto empty = gripper_->Close(1.0, 1.0, Millis(20000));
  ASSERT_TRUE(empty);
  EXPECT_FALSE(empty->object_detected());
  EXPECT_NEAR(empty->position, 1.0, 1e-9);
  // Same position again: needs (and gets) the rGTO 0 -> 1 edge.
  auto again = gripper_->Close(1.0, 1.0, Millis(20000));
  ASSERT_TRUE(again);
  EXPECT_EQ(again->object, ObjectStatus::kAtRequest);
}

TEST_P(RobotiqSimTest, InjectedFaultIsReportedAndResetClearsIt) {
  ASSERT_TRUE(gripper_->Activate(Millis(20000)));
  sim_->InjectFault(0x0E);
  auto r = gripper_->Close(1.0, 1.0, Millis(20000));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, RobotErrorCode::kGripperFault);
  EXPECT_NE(r.error().message.find("0x0E"), std::string::npos) << r.error().message;
  auto s = gripper_->Status(Millis(2000));
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, RobotErrorCode::kGripperFault);
  // Re-activation starts with a reset (rACT = 0), which clears the fault.
  ASSERT_TRUE(gripper_->Activate(Millis(20000)));
  auto ok = gripper_->Status(Millis(2000));
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->fault, 0);
}

TEST_P(RobotiqSimTest, StalledServerTimesOutDroppedClientReconnects) {
  ASSERT_TRUE(gripper_->Activate(Millis(20000)));
  sim_->SetStalled(true);
  const auto t0 = std::chrono::steady_clock::now();
  auto r = gripper_->Status(Millis(2000));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, RobotErrorCode::kTimeout) << r.error().ToString();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(30));  // bounded, not timed
  sim_->SetStalled(false);
  // The client dropped the link after the timeout; the next call reconnects.
  auto ok = gripper_->Status(Millis(2000));
  ASSERT_TRUE(ok) << ok.error().ToString();
  sim_->DropClient();
  // The dropped connection is reported as such (never a hang), and the next call reconnects.
  auto dropped = gripper_->Status(Millis(2000));
  ASSERT_FALSE(dropped);
  EXPECT_EQ(dropped.error().code, RobotErrorCode::kConnection) << dropped.error().ToString();
  auto back = gripper_->Status(Millis(2000));
  EXPECT_TRUE(back) << back.error().ToString();
}

TEST_P(RobotiqSimTest, RuleFaultsExceptionsAndMalformedRequests) {
  // rGTO without rACT: fault 0x07 from the device, mapped to kGripperFault.
  Request r;
  r.gto = true;  // act = false
  sim_->SetObjectPosition(-1);
  // Write through a second client so the gripper class's own checks do not intervene.
  auto c = net::Connect("127.0.0.1", sim_->port(), Millis(5000));
  ASSERT_TRUE(c);
  const Registers8 regs = PackRegisters(EncodeRequest(GetParam(), r));
  ASSERT_TRUE(net::SendAll(c->fd(), ModbusWriteMultipleAdu(1, 2, 0, regs.data(), 3), Millis(5000)));
  uint8_t reply[12];
  ASSERT_TRUE(net::RecvExact(c->fd(), reply, sizeof reply, Millis(5000)));
  EXPECT_EQ(reply[7], 0x10);
  EXPECT_EQ(sim_->status().fault, 0x07);
  // Out-of-range address: Modbus exception 0x02 (illegal data address).
  ASSERT_TRUE(net::SendAll(c->fd(), ModbusReadInputAdu(2, 2, 100, 8), Millis(5000)));
  uint8_t exc[9];
  ASSERT_TRUE(net::RecvExact(c->fd(), exc, sizeof exc, Millis(5000)));
  EXPECT_EQ(exc[7], 0x84);
  EXPECT_EQ(exc[8], 0x02);
  // Unsupported function code (FC03 read holding registers): exception 0x01.
  std::string fc3 = ModbusReadInputAdu(3, 2, 0, 8);
  fc3[7] = 0x03;
  ASSERT_TRUE(net::SendAll(c->fd(), fc3, Millis(5000)));
  ASSERT_TRUE(net::RecvExact(c->fd(), exc, sizeof exc, Millis(5000)));
  EXPECT_EQ(exc[7], 0x83);
  EXPECT_EQ(exc[8], 0x01);
  // A truncated request (header promises more than arrives) neither hangs nor kills the server.
  const std::string partial = ModbusReadInputAdu(4, 2, 0, 8).substr(0, 9);
  ASSERT_TRUE(net::SendAll(c->fd(), partial, Millis(5000)));
  c->Close();
  // The driver's connection is still served (raw status: the 0x07 fault is still latched).
  // Input registers refresh at the gripper's 100 Hz, so poll (bounded) for the latched fault.
  EXPECT_TRUE(testing_util::Eventually([&] {
    auto fresh = gripper_->RawStatus();
    return fresh && fresh->fault == 0x07;
  }));
  auto mapped = gripper_->Status(Millis(2000));
  ASSERT_FALSE(mapped);
  EXPECT_EQ(mapped.error().code, RobotErrorCode::kGripperFault);
}

INSTANTIATE_TEST_SUITE_P(Models, RobotiqSimTest, ::testing::Values(Model::k3Finger, Model::k2F85),
                         [](const ::testing::TestParamInfo<Model>& p) {
                           return p.param == Model::k3Finger ? "ThreeFinger" : "TwoF85";
                         });

}  // namespace
}  // namespace tongs::robot::robotiq
