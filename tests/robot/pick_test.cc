// Pick executor end to end against the loopback UR controller and Robotiq server: the happy
// path and every fault path (protective stop during the approach, gripper fault at close, no
// object, connection dropped mid-lift, unreachable grasp), each ending in a defined safe state.
#include "robot/pick.h"

#include <gtest/gtest.h>

#include "robot/robot_url.h"
#include "robot/robotiq/robotiq_gripper.h"
#include "robot/robotiq/robotiq_sim.h"
#include "robot/ur/ur5_arm.h"
#include "robot/ur/ur_sim.h"
#include "test_util.h"

namespace tongs::robot {
namespace {

class PickTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ur::UrSimConfig uc;
    uc.speed_scale = 5.0;
    uc.unlock_delay_s = 0.2;
    uc.send_stall_close_ms = 10000;
    ur_sim_ = std::make_unique<ur::UrSim>(uc);
    ASSERT_TRUE(ur_sim_->Start());
    robotiq::RobotiqSimConfig gc;
    gc.activation_time_s = 0.2;
    gc.object_position = 140;
    gripper_sim_ = std::make_unique<robotiq::RobotiqSim>(gc);
    ASSERT_TRUE(gripper_sim_->Start());

    ur::Ur5Config ac;
    ac.dashboard_port = ur_sim_->dashboard_port();
    ac.secondary_port = ur_sim_->secondary_port();
    ac.rtde_port = ur_sim_->rtde_port();
    ac.io_timeout_ms = 5000;
    arm_ = std::make_unique<ur::Ur5Arm>(ac);
    ASSERT_TRUE(arm_->Connect(Millis(10000)));
    robotiq::RobotiqConfig rc;
    rc.host = "127.0.0.1";
    rc.port = gripper_sim_->port();
    rc.response_timeout_ms = 2000;
    gripper_ = std::make_unique<robotiq::RobotiqGripper>(rc);
    ASSERT_TRUE(gripper_->Connect(Millis(5000)));

    config_.move_timeout_s = 60;
    config_.gripper_timeout_s = 30;
    config_.approach_speed_m_s = 0.1;
    executor_ = std::make_unique<PickExecutor>(*arm_, *gripper_, config_);
    // A grasp the arm can reach: the TCP pose of a comfortable configuration.
    const Joints q{0.3, -1.3, 1.7, -1.9, -1.57, 0.2};
    grasp_.T_base_grasp = ForwardKinematics(q) * config_.T_flange_tcp.ToIsometry();
    grasp_.width_m = 0.04;
    ASSERT_TRUE(executor_->Reachable(grasp_));
  }
  void ExpectArmAtRest() {
    EXPECT_TRUE(testing_util::Eventually([&] { return !ur_sim_->state().program_running; }));
  }

  PickConfig config_;
  GraspToExecute grasp_;
  std::unique_ptr<ur::UrSim> ur_sim_;
  std::unique_ptr<robotiq::RobotiqSim> gripper_sim_;
  std::unique_ptr<ur::Ur5Arm> arm_;
  std::unique_ptr<robotiq::RobotiqGripper> gripper_;
  std::unique_ptr<PickExecutor> executor_;
};

TEST_F(PickTest, HappyPath) {
  const PickOutcome out = executor_->Execute(grasp_);
  ASSERT_TRUE(out.success) << out.Summary();
  EXPECT_EQ(out.stage, PickStage::kDone);
  EXPECT_TRUE(out.safe_state);
  EXPECT_EQ(out.error.code, RobotErrorCode::kNone);
  const auto st = ur_sim_->state();
  const Joints home = config_.home_q.ToJoints();
  for (int j = 0; j < 6; ++j) EXPECT_NEAR(st.q[j], home[j], 1e-6);
  EXPECT_EQ(st.motions_started, 6u);  // pre-grasp, approach, lift, retreat, place, home
  EXPECT_EQ(gripper_sim_->status().position, 0);  // released at the place pose
  EXPECT_FALSE(st.program_running);
}

TEST_F(PickTest, ProtectiveStopDuringApproach) {
  ur_sim_->ArmFaultOnMotion(ur::SimFault::kProtectiveStop, 2, 0.5);  // 1 pre-grasp, 2 approach
  const PickOutcome out = executor_->Execute(grasp_);
  EXPECT_FALSE(out.success);
  EXPECT_EQ(out.stage, PickStage::kApproach) << out.Summary();
  EXPECT_EQ(out.error.code, RobotErrorCode::kProtectiveStop) << out.Summary();
  EXPECT_TRUE(out.safe_state) << out.Summary();
  EXPECT_FALSE(out.object_held);
  ExpectArmAtRest();
  EXPECT_EQ(gripper_sim_->status().position, 0);  // never closed
  // Recovery, then the same grasp succeeds.
  ASSERT_TRUE(arm_->RecoverProtectiveStop(Millis(20000)));
  EXPECT_TRUE(executor_->Execute(grasp_).success);
}

TEST_F(PickTest, GripperFaultAtClose) {
  gripper_sim_->InjectFaultOnMove(0x0E, 2);  // 1 = open before approach, 2 = close
  const PickOutcome out = executor_->Execute(grasp_);
  EXPECT_FALSE(out.success);
  EXPECT_EQ(out.stage, PickStage::kClose) << out.Summary();
  EXPECT_EQ(out.error.code, RobotErrorCode::kGripperFault);
  EXPECT_NE(out.error.message.find("0x0E"), std::string::npos) << out.Summary();
  EXPECT_TRUE(out.safe_state) << out.Summary();
  ExpectArmAtRest();
  EXPECT_FALSE(gripper_sim_->request().gto);  // fingers halted
}

TEST_F(PickTest, NoObjectBacksOut) {
  gripper_sim_->SetObjectPosition(-1);
  const PickOutcome out = executor_->Execute(grasp_);
  EXPECT_FALSE(out.success);
  EXPECT_EQ(out.stage, PickStage::kClose);
  EXPECT_EQ(out.error.code, RobotErrorCode::kNoObject) << out.Summary();
  EXPECT_TRUE(out.safe_state);
  EXPECT_EQ(gripper_sim_->status().position, 0);  // re-opened
  // Backed out to the pre-grasp: flange 10 cm back along the approach axis.
  const Isometry3 T_pre = grasp_.T_base_grasp * Eigen::Translation<Scalar, 3>(-config_.approach_distance_m, 0, 0) *
                          config_.T_flange_tcp.ToIsometry().inverse(Eigen::Isometry);
  EXPECT_LT((ForwardKinematics(ur_sim_->state().q).translation() - T_pre.translation()).norm(), 1e-6);
}

TEST_F(PickTest, ConnectionDroppedDuringLift) {
  ur_sim_->ArmFaultOnMotion(ur::SimFault::kDisconnect, 3, 0.3);  // 3 = lift
  const PickOutcome out = executor_->Execute(grasp_);
  EXPECT_FALSE(out.success);
  EXPECT_EQ(out.stage, PickStage::kLift) << out.Summary();
  EXPECT_EQ(out.error.code, RobotErrorCode::kConnection) << out.Summary();
  EXPECT_TRUE(out.safe_state) << out.Summary();  // Stop reconnected and halted the arm
  EXPECT_TRUE(out.object_held);
  ExpectArmAtRest();
  EXPECT_EQ(gripper_sim_->status().position, 140);  // the part was not dropped
}

TEST_F(PickTest, UnreachableGraspMovesNothing) {
  GraspToExecute far = grasp_;
  far.T_base_grasp.translation() = Vec3(2.0, 0.0, 0.5);
  EXPECT_FALSE(executor_->Reachable(far));
  const PickOutcome out = executor_->Execute(far);
  EXPECT_EQ(out.error.code, RobotErrorCode::kUnreachable);
  EXPECT_TRUE(out.safe_state);
  EXPECT_EQ(ur_sim_->state().motions_started, 0u);
  // The ranked-list entry point skips it and takes the next reachable grasp.
  const std::vector<GraspToExecute> ranked{far, grasp_};
  const PickAttempt a = PickBestReachable(*executor_, ranked);
  EXPECT_EQ(a.grasp_index, 1);
  EXPECT_TRUE(a.outcome.success) << a.outcome.Summary();
  EXPECT_EQ(PickBestReachable(*executor_, std::vector<GraspToExecute>{far}).grasp_index, -1);
}

TEST(PickConfigTest, ValidationNamesTheField) {
  PickConfig c;
  c.approach_distance_m = -1;
  try {
    c.Validate("pick.");
    FAIL() << "expected a validation error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("pick.approach_distance_m"), std::string::npos) << e.what();
  }
  PickConfig d;
  d.T_flange_tcp.z_m = std::nan("");
  EXPECT_THROW(d.Validate("pick."), Error);
  // Pose round trip through the config representation.
  const Isometry3 T = ForwardKinematics({0.1, -1, 1, -1, 1, 0.5});
  EXPECT_LT((PoseConfig::FromIsometry(T).ToIsometry().matrix() - T.matrix()).norm(), 1e-12);
  // Camera-frame grasps are mapped with T_base_camera.
  PickConfig e;
  e.T_base_camera = {0.5, 0, 0.8, 0, M_PI, 0};
  const GraspToExecute g = GraspFromCamera(Isometry3::Identity(), 0.03, 0.05, e);
  EXPECT_LT((g.T_base_grasp.matrix() - e.T_base_camera.ToIsometry().matrix()).norm(), 1e-15);
}

TEST(RobotUrl, ParsesArmAndGripper) {
  ur::Ur5Config a;
  ASSERT_TRUE(ParseArmUrl("ur5://10.0.0.2", a));
  EXPECT_EQ(a.host, "10.0.0.2");
  EXPECT_EQ(a.dashboard_port, 29999);
  EXPECT_EQ(a.secondary_port, 30002);
  EXPECT_EQ(a.rtde_port, 30004);
  ASSERT_TRUE(ParseArmUrl("ur5://127.0.0.1:40000", a));
  EXPECT_EQ(a.dashboard_port, 39999);
  EXPECT_EQ(a.rtde_port, 40004);
  EXPECT_FALSE(ParseArmUrl("ur10://x", a));
  EXPECT_FALSE(ParseArmUrl("ur5://:1", a));
  EXPECT_FALSE(ParseArmUrl("ur5://h:abc", a));
  robotiq::RobotiqConfig g;
  ASSERT_TRUE(ParseGripperUrl("robotiq3f://192.168.1.11", g));
  EXPECT_EQ(g.port, 502);
  EXPECT_EQ(g.model, robotiq::Model::k3Finger);
  ASSERT_TRUE(ParseGripperUrl("robotiq2f://127.0.0.1:15020", g));
  EXPECT_EQ(g.port, 15020);
  EXPECT_EQ(g.model, robotiq::Model::k2F85);
  EXPECT_FALSE(ParseGripperUrl("modbus://x", g));
}

}  // namespace
}  // namespace tongs::robot
