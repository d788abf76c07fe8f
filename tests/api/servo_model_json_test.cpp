// The velocity-servo model file (api/servo_model_json, docs/velocity-reference.md §2): what
// servo_model_json writes, parse_servo_model_json reads back; bad files are refused with
// pointers.
#include "optrack/api/servo_model_json.hpp"

#include <gtest/gtest.h>

#include <string>

#include "optrack/api/robot_json.hpp"

namespace {

using nlohmann::json;

// A result as identify_velocity_servo shapes it, with made-up numbers (no simulation).
optrack::sim::ServoIdentificationResult made_up(int joints, int configurations) {
  optrack::sim::ServoIdentificationResult r;
  r.period_s = 0.004;
  for (int c = 0; c < configurations; ++c) r.configurations.push_back(Eigen::VectorXd::Constant(joints, 0.1 * c));
  r.held_out_configuration = Eigen::VectorXd::Constant(joints, 0.05);
  for (int i = 0; i < joints; ++i) {
    optrack::sim::ServoJointIdentification j;
    j.constant.status = optrack::engine::VelocityServoFitStatus::kOk;
    j.constant.model = {0.004 + 0.001 * i, 1.0 + 0.01 * i};
    for (int c = 0; c < configurations; ++c) {
      optrack::engine::VelocityServoFit f;
      f.status = optrack::engine::VelocityServoFitStatus::kOk;
      f.model = {0.003 + 0.001 * c, 1.0};
      j.per_configuration.push_back(f);
      j.inertia_kg_m2.push_back(1.0 + c);
    }
    r.joints.push_back(j);
  }
  return r;
}

TEST(ServoModelJson, RoundTrip) {
  optrack::sim::ServoIdentificationOptions o;
  o.scene.robot = optrack::api::builtin_robot("irb140");
  const auto r = made_up(6, 5);
  const json j = optrack::api::servo_model_json(r, o, o.scene.robot);
  EXPECT_EQ(j["format"], optrack::api::kServoModelFormat);
  EXPECT_EQ(j["control"], "velocity_reference");
  const auto file = optrack::api::parse_servo_model_json(json::parse(j.dump()));
  EXPECT_DOUBLE_EQ(file.period_s, 0.004);
  ASSERT_EQ(file.joints.size(), 6U);
  for (int i = 0; i < 6; ++i) {
    EXPECT_DOUBLE_EQ(file.joints[i].M_s, r.joints[i].constant.model.M_s);
    EXPECT_DOUBLE_EQ(file.joints[i].D, r.joints[i].constant.model.D);
    EXPECT_EQ(file.joint_names[i], o.scene.robot.joints[i].name);
  }
  ASSERT_EQ(file.configurations.size(), 5U);
  ASSERT_EQ(file.table.size(), 5U);
  EXPECT_DOUBLE_EQ(file.configurations[2][3], 0.2);
  EXPECT_DOUBLE_EQ(file.table[4][1].M_s, 0.007);
}

void expect_refused(const json& j, const std::string& pointer) {
  try {
    (void)optrack::api::parse_servo_model_json(j);
    ADD_FAILURE() << "accepted: " << j.dump();
  } catch (const optrack::api::ValidationError& e) {
    bool found = false;
    for (const auto& f : e.errors()) found = found || f.pointer == pointer;
    EXPECT_TRUE(found) << pointer << " not in: " << e.what();
  }
}

TEST(ServoModelJson, RefusesBadFiles) {
  const json good = json::parse(R"({"control": "velocity_reference", "period_s": 0.004,
                                    "joints": [{"M_s": 0.004, "D": 1.0}]})");
  EXPECT_NO_THROW((void)optrack::api::parse_servo_model_json(good));
  json j = good;
  j["control"] = "torque";
  expect_refused(j, "/control");
  j = good;
  j.erase("period_s");
  expect_refused(j, "/period_s");
  j = good;
  j["joints"][0]["M_s"] = -1.0;
  expect_refused(j, "/joints/0/M_s");
  j = good;
  j["joints"][0].erase("D");
  expect_refused(j, "/joints/0/D");
  j = good;
  j["joints"] = json::array();
  expect_refused(j, "/joints");
  j = good;
  j["configurations"] = json::parse(R"([{"q_rad": [0, 1], "joints": [{"M_s": 0.004, "D": 1}]}])");
  expect_refused(j, "/configurations/0/q_rad");
  expect_refused(json::array(), "");
}

}  // namespace
