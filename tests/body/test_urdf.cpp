// URDF parsing (phase 1) and body config reading: the VOR model's values, other joint types, and
// clear errors (file, line, element, value) for malformed input.
#include <gtest/gtest.h>

#include <string>

#include "body_server/body_config.h"
#include "body_server/body_plant.h"
#include "body_server/urdf_model.h"
#include "tests/body/body_test_util.h"

namespace vorloop::body {
namespace {

// Runs `parse`, expects UrdfError, and checks that every fragment occurs in the message.
template <class F>
void ExpectErrorWith(F parse, std::initializer_list<std::string> fragments) {
  try {
    parse();
    ADD_FAILURE() << "no error thrown";
  } catch (const std::exception& e) {
    for (const std::string& f : fragments) {
      EXPECT_NE(std::string(e.what()).find(f), std::string::npos)
          << "message: " << e.what() << "\nmissing: " << f;
    }
  }
}

void ExpectUrdfError(const std::string& xml, std::initializer_list<std::string> fragments) {
  ExpectErrorWith([&] { ParseUrdfString(xml, "bad.urdf"); }, fragments);
}

TEST(Urdf, ReadsTheVorHeadModel) {
  const UrdfModel m = ParseUrdfFile(test::RepoPath("configs/body/icub_vor_head.urdf"));
  EXPECT_EQ(m.name, "icub_vor_head");
  EXPECT_EQ(m.links[m.root_link].name, "base");
  ASSERT_EQ(m.joints.size(), 6u);
  EXPECT_EQ(m.JointNames(),
            "neck_pitch, neck_roll, neck_yaw, eye_tilt, left_eye_pan, right_eye_pan");
  const UrdfJoint& yaw = m.joints[m.FindJoint("neck_yaw")];
  EXPECT_EQ(yaw.type, UrdfJointType::kRevolute);
  EXPECT_EQ(yaw.parent, "neck_2");
  EXPECT_EQ(yaw.child, "head");
  EXPECT_DOUBLE_EQ(yaw.axis_J[2], 1.0);
  EXPECT_DOUBLE_EQ(yaw.lower, -0.959931);
  EXPECT_DOUBLE_EQ(yaw.upper, 0.959931);
  EXPECT_DOUBLE_EQ(yaw.damping, 1.0);
  const UrdfJoint& roll = m.joints[m.FindJoint("neck_roll")];
  EXPECT_DOUBLE_EQ(roll.axis_J[0], -1.0);
  EXPECT_DOUBLE_EQ(roll.X_PJ.p_m[2], 0.0095);
  const UrdfLink& head = m.links[m.FindLink("head")];
  EXPECT_DOUBLE_EQ(head.mass_kg, 3.0);
  EXPECT_DOUBLE_EQ(head.X_LI.p_m[0], 0.0185);
  EXPECT_DOUBLE_EQ(head.X_LI.p_m[2], 0.1108);
  EXPECT_EQ(head.visuals.size(), 1u);
  const UrdfJoint& left = m.joints[m.FindJoint("left_eye_pan")];
  EXPECT_DOUBLE_EQ(left.X_PJ.p_m[1], -0.034);
  EXPECT_DOUBLE_EQ(left.upper, 0.942477796);
}

// docs/model.md §7.7: the reduced mass matrix M_hh = 0.0457245 kg·m². Checked through the dynamics:
// a torque step on neck_yaw with the eyes free gives the head an initial acceleration τ/M_hh',
// where M_hh' = M_hh − 2·I_e (the free eyes' inertia does not follow the head at first: Schur
// complement of M = [[M_hh, I_e, I_e], [I_e, I_e, 0], [I_e, 0, I_e]]).
TEST(Urdf, VorModelHasTheSpecMassMatrix) {
  const UrdfModel m = ParseUrdfFile(test::RepoPath("configs/body/icub_vor_head.urdf"));
  const BodyConfig c = test::ConfigFromYaml(R"(
physics: {window_steps: 1, gravity_m_s2: [0, 0, -9.8]}
sensors: {joint_state_lag_steps: 0}
locked_joints: [neck_pitch, neck_roll, eye_tilt]
)");
  const auto plant = BodyPlant::Build(m, c);
  BodyState s = plant->MakeInitialState();
  JointState js = plant->MakeJointState();
  const int head = plant->joint_index("neck_yaw");
  const JointCommand torque{head, CommandMode::kEffort, 1.0};
  ASSERT_TRUE(plant->StepWindow(&torque, 1, &s, &js));
  const double m_hh =
      (0.01 + 3 * 0.0185 * 0.0185) + (0.01 + 0.5 * 0.0023611) + 2 * (0.01 + 0.5 * 0.0035171);
  EXPECT_NEAR(m_hh, 0.0457245, 2e-7);  // docs/model.md §7.7 rounds d² to 5 significant digits
  // One 1 ms semi-implicit Euler step from rest: u = h·τ/M_hh'; the inputs of docs/model.md §7.7
  // are rounded (d² to 5 digits), hence 1e-4 relative.
  EXPECT_NEAR(js.velocity[head], 1e-3 * 1.0 / (m_hh - 2 * 0.01), 1e-4 * js.velocity[head]);
}

TEST(Urdf, LoadsPrismaticContinuousAndFixedJoints) {
  const std::string xml = R"(<robot name="mix"><link name="world"/>
    <joint name="weld" type="fixed"><parent link="world"/><child link="post"/>
      <origin xyz="0 0 1"/></joint>
    <link name="post"><inertial><mass value="2"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
    <joint name="lift" type="prismatic"><parent link="post"/><child link="carriage"/>
      <axis xyz="0 0 1"/><limit lower="-10" upper="10" effort="100" velocity="10"/></joint>
    <link name="carriage"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
    <joint name="spin" type="continuous"><parent link="carriage"/><child link="disc"/>
      <axis xyz="0 0 1"/></joint>
    <link name="disc"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  </robot>)";
  const UrdfModel m = ParseUrdfString(xml, "mix.urdf");
  ASSERT_EQ(m.joints.size(), 3u);
  EXPECT_EQ(m.joints[1].type, UrdfJointType::kPrismatic);
  EXPECT_EQ(m.joints[2].type, UrdfJointType::kContinuous);
  EXPECT_FALSE(m.joints[2].has_limits);
  const auto plant =
      BodyPlant::Build(m, test::ConfigFromYaml("sensors: {joint_state_lag_steps: 0}"));
  EXPECT_EQ(plant->joint_names(), (std::vector<std::string>{"lift", "spin"}));
  // Free fall of the carriage + disc (2 kg) along the slider under gravity, semi-implicit Euler:
  // u_k = −g·h·k, q_k = −g·h²·k(k+1)/2.
  BodyState s = plant->MakeInitialState();
  JointState js = plant->MakeJointState();
  for (int w = 0; w < 10; ++w) plant->AdvanceWindow(&s, &js);
  const double k = 100, h = 1e-3, g = 9.8;
  EXPECT_NEAR(js.velocity[0], -g * h * k, 1e-9);
  EXPECT_NEAR(js.position[0], -g * h * h * k * (k + 1) / 2, 1e-9);
  EXPECT_DOUBLE_EQ(js.velocity[1], 0.0);
}

const char kGood[] = R"(<robot name="r"><link name="a"/>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="b"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>)";

std::string Replace(std::string s, const std::string& from, const std::string& to) {
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return s.replace(at, from.size(), to);
}

TEST(UrdfErrors, GoodBaseCaseParses) { EXPECT_NO_THROW(ParseUrdfString(kGood, "good.urdf")); }

TEST(UrdfErrors, MissingParentLink) {
  ExpectUrdfError(Replace(kGood, "<parent link=\"a\"/>", "<parent link=\"nope\"/>"),
                  {"bad.urdf:2:", "joint 'j'", "parent link 'nope' is not a link", "links: a, b"});
  ExpectUrdfError(Replace(kGood, "<parent link=\"a\"/>", ""), {"joint 'j'", "missing <parent"});
}

TEST(UrdfErrors, BadNumber) {
  ExpectUrdfError(Replace(kGood, "upper=\"1\"", "upper=\"1.0x\""),
                  {"bad.urdf:3:", "joint 'j'", "upper=\"1.0x\"", "'1.0x' is not a finite number"});
  ExpectUrdfError(Replace(kGood, "<mass value=\"1\"/>", "<mass value=\"nan\"/>"),
                  {"link 'b'", "'nan' is not a finite number"});
  ExpectUrdfError(Replace(kGood, "<joint name=\"j\" type=\"revolute\">",
                          "<joint name=\"j\" type=\"revolute\"><origin xyz=\"1 2\"/>"),
                  {"joint 'j'", "has 2 numbers, expected 3"});
  ExpectUrdfError(Replace(kGood, "lower=\"-1\"", "lower=\"2\""), {"lower=2 is above upper=1"});
}

TEST(UrdfErrors, UnknownJointType) {
  ExpectUrdfError(Replace(kGood, "type=\"revolute\"", "type=\"banana\""),
                  {"bad.urdf:2:", "joint 'j'", "unsupported joint type 'banana'",
                   "supported: revolute, continuous, prismatic, fixed"});
  ExpectUrdfError(Replace(kGood, "type=\"revolute\"", "type=\"floating\""),
                  {"unsupported joint type 'floating'"});
}

TEST(UrdfErrors, Cycle) {
  const std::string cyclic = R"(<robot name="r"><link name="root"/><link name="a"/><link name="b"/>
  <joint name="ra" type="fixed"><parent link="root"/><child link="x"/></joint>
  <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
  <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>
  <link name="x"/></robot>)";
  ExpectUrdfError(cyclic, {"cycle", "a URDF must be a tree"});
}

TEST(UrdfErrors, MasslessMovingLinkIsRejectedAtBuild) {
  const UrdfModel m =
      ParseUrdfString(Replace(kGood,
                              "<inertial><mass value=\"1\"/><inertia ixx=\"1\" iyy=\"1\" "
                              "izz=\"1\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial>",
                              ""),
                      "massless.urdf");
  ExpectErrorWith([&] { BodyPlant::Build(m, BodyConfig{}); },
                  {"massless.urdf", "joint 'j'", "singular mass matrix"});
}

TEST(UrdfErrors, StructureProblems) {
  ExpectUrdfError(Replace(kGood, "<link name=\"b\">", "<link name=\"a\">"),
                  {"link 'a' is defined twice (first at line 1)"});
  ExpectUrdfError(Replace(kGood, "</robot>", "<link name=\"c\"/></robot>"),
                  {"exactly one root link", "found 2"});
  ExpectUrdfError(
      Replace(kGood, "<limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>", ""),
      {"a revolute joint needs <limit"});
  ExpectUrdfError("<robot name=\"r\"><link name=\"a\"></robot>", {"bad.urdf:", "malformed XML"});
  ExpectUrdfError("<model/>", {"the root element must be <robot>"});
  ExpectErrorWith([] { ParseUrdfFile("/nonexistent/x.urdf"); },
                  {"/nonexistent/x.urdf", "cannot open"});
}

TEST(BodyConfigErrors, UnknownNamesListTheKnownOnes) {
  const UrdfModel m = ParseUrdfFile(test::RepoPath("configs/body/icub_vor_head.urdf"));
  ExpectErrorWith(
      [&] { BodyPlant::Build(m, test::ConfigFromYaml("servos:\n  neck_yawn: {}\n")); },
      {"test.yaml:2", "no joint 'neck_yawn'", "known: neck_pitch, neck_roll, neck_yaw"});
  ExpectErrorWith(
      [&] { BodyPlant::Build(m, test::ConfigFromYaml("locked_joints: [eye_tilt, nose]\n")); },
      {"test.yaml:1", "no joint 'nose'"});
  ExpectErrorWith(
      [&] {
        BodyPlant::Build(
            m, test::ConfigFromYaml("locked_joints: [neck_yaw]\nservos:\n  neck_yaw: {}\n"));
      },
      {"joint 'neck_yaw' is locked"});
  ExpectErrorWith(
      [&] {
        BodyPlant::Build(
            m, test::ConfigFromYaml("eye_version: {left: left_eye_pan, right: right_eye_pan}\n"));
      },
      {"eye joint 'left_eye_pan' has no servo"});
  ExpectErrorWith([&] { BodyPlant::Build(m, test::ConfigFromYaml("sensors: {gyro_link: hed}\n")); },
                  {"test.yaml:1", "no link 'hed'", "known: base"});
  const auto plant = BodyPlant::Build(m, test::ConfigFromYaml(""));
  ExpectErrorWith([&] { plant->joint_index("eye_versio"); },
                  {"no joint 'eye_versio'", "known: neck_pitch"});
}

TEST(BodyConfigErrors, BadValuesNameFileLineAndKey) {
  ExpectErrorWith([] { test::ConfigFromYaml("physics: {integrator: euler}\n"); },
                  {"test.yaml:1", "integrator", "euler"});
  ExpectErrorWith([] { test::ConfigFromYaml("physics: {step_us: -1}\n"); },
                  {"test.yaml:1", "step_us"});
  ExpectErrorWith([] { test::ConfigFromYaml("sensors: {joint_state_lag_steps: 10}\n"); },
                  {"joint_state_lag_steps (10) must be < physics.window_steps (10)"});
  ExpectErrorWith([] { test::ConfigFromYaml("servoz: {}\n"); }, {"servoz"});
  ExpectErrorWith([] { test::ConfigFromYaml("servos:\n  neck_yaw: {velocity: {kp: 1, kq: 2}}\n"); },
                  {"test.yaml:2", "kq"});
}

}  // namespace
}  // namespace vorloop::body
