// The velocity-servo model file (api/servo_model_json, docs/velocity-reference.md §2): what
// servo_model_json writes, parse_servo_model_json reads back; bad files are refused with
// pointers.
#include "optrack/api/servo_model_json.hpp"

#include <gtest/gtest.h>

#include <string>

#include "optrack/api/problem_json.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/engine/torque_model.hpp"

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

// parse(j) throws a ValidationError naming `pointer`.
template <typename Parse>
void expect_refused_by(Parse parse, const json& j, const std::string& pointer) {
  try {
    (void)parse(j);
    ADD_FAILURE() << "accepted: " << j.dump();
  } catch (const optrack::api::ValidationError& e) {
    bool found = false;
    for (const auto& f : e.errors()) found = found || f.pointer == pointer;
    EXPECT_TRUE(found) << pointer << " not in: " << e.what();
  }
}

void expect_refused(const json& j, const std::string& pointer) {
  expect_refused_by([](const json& b) { return optrack::api::parse_servo_model_json(b); }, j, pointer);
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

// --- a velocity-reference problem (docs/formats.md §2.8) reads the model ---------------------

json six_joint_body() {
  json q = json::array();
  for (int k = 0; k < 5; ++k) q.push_back({0.1 * k, 0.3, 0.2, 0.0, 0.8, 0.05 * k});
  return {{"q", q}, {"control", "velocity_reference"},
          {"velocity_reference", {{"time_constant_s", 0.004}, {"bound_rad_s", 0.221}}}};
}

void expect_problem_refused(const json& body, const std::string& pointer) {
  expect_refused_by([](const json& b) { return optrack::api::parse_problem(b); }, body, pointer);
}

const optrack::engine::ConstantModel& control_model(const optrack::api::ProblemRequest& p) {
  return dynamic_cast<const optrack::engine::ConstantModel&>(*p.problem.control_model);
}

TEST(VelocityReferenceProblem, TimeConstantGivesTheIdealServoAndKeepsTheRobotsLimits) {
  const auto p = optrack::api::parse_problem(six_joint_body());
  EXPECT_EQ(p.problem.control, optrack::engine::ControlSignal::kVelocityReference);
  const auto& m = control_model(p);
  EXPECT_TRUE(m.inertia().isApprox(0.004 * Eigen::MatrixXd::Identity(6, 6)));
  EXPECT_TRUE(m.viscous().isApprox(Eigen::MatrixXd::Identity(6, 6)));
  ASSERT_TRUE(p.problem.limits.control_max.has_value());
  EXPECT_TRUE(p.problem.limits.control_max->isApprox(Eigen::VectorXd::Constant(6, 0.221)));
  EXPECT_TRUE(p.problem.limits.control_min->isApprox(Eigen::VectorXd::Constant(6, -0.221)));
  // The robot (default IRB140) still bounds torques and speeds.
  EXPECT_EQ(p.model_kind, "rigid_body");
  EXPECT_TRUE(p.problem.limits.torque_max.has_value());
  EXPECT_TRUE(p.problem.limits.velocity.has_value());
  const json solved = optrack::api::solved_problem_json(six_joint_body(), p);
  EXPECT_EQ(solved["control"], "velocity_reference");
  const auto again = optrack::api::parse_problem(solved);
  EXPECT_TRUE(control_model(again).inertia().isApprox(m.inertia()));
  // A torque problem names its control too.
  json torque = six_joint_body();
  torque.erase("control");
  torque.erase("velocity_reference");
  const auto t = optrack::api::parse_problem(torque);
  EXPECT_EQ(t.problem.control, optrack::engine::ControlSignal::kTorque);
  EXPECT_EQ(t.problem.control_model, nullptr);
  EXPECT_EQ(optrack::api::solved_problem_json(torque, t)["control"], "torque");
}

TEST(VelocityReferenceProblem, InlineAndPerJointValues) {
  json body = six_joint_body();
  body["velocity_reference"] = {{"M_s", {0.004, 0.005, 0.006, 0.004, 0.004, 0.008}},
                                {"D", 0.98},
                                {"bound_rad_s", {0.2, 0.2, 0.3, 0.4, 0.4, 0.5}}};
  const auto p = optrack::api::parse_problem(body);
  EXPECT_DOUBLE_EQ(control_model(p).inertia()(5, 5), 0.008);
  EXPECT_DOUBLE_EQ(control_model(p).viscous()(2, 2), 0.98);
  EXPECT_DOUBLE_EQ((*p.problem.limits.control_max)[3], 0.4);
}

TEST(VelocityReferenceProblem, ReadsTheServoModelFile) {
  optrack::sim::ServoIdentificationOptions o;
  o.scene.robot = optrack::api::builtin_robot("irb140");
  const auto r = made_up(6, 2);
  json body = six_joint_body();
  body["velocity_reference"] = {{"servo_model", optrack::api::servo_model_json(r, o, o.scene.robot)},
                                {"bound_rad_s", 0.221}};
  const auto p = optrack::api::parse_problem(body);
  for (int i = 0; i < 6; ++i) {
    EXPECT_DOUBLE_EQ(control_model(p).inertia()(i, i), r.joints[i].constant.model.M_s);
    EXPECT_DOUBLE_EQ(control_model(p).viscous()(i, i), r.joints[i].constant.model.D);
  }
  body["velocity_reference"]["servo_model"]["joints"][2]["M_s"] = -1.0;
  expect_problem_refused(body, "/velocity_reference/servo_model/joints/2/M_s");
}

TEST(VelocityReferenceProblem, RefusesBadBodiesWithPointers) {
  json b = six_joint_body();
  b["control"] = "voltage";
  expect_problem_refused(b, "/control");
  b = six_joint_body();
  b["control"] = "torque";
  expect_problem_refused(b, "/velocity_reference");
  b = six_joint_body();
  b.erase("velocity_reference");
  expect_problem_refused(b, "/velocity_reference");
  b = six_joint_body();
  b["velocity_reference"]["M_s"] = 0.004;  // two models
  expect_problem_refused(b, "/velocity_reference");
  b = six_joint_body();
  b["velocity_reference"].erase("bound_rad_s");
  expect_problem_refused(b, "/velocity_reference/bound_rad_s");
  b = six_joint_body();
  b["velocity_reference"]["bound_rad_s"] = {0.2, 0.2};
  expect_problem_refused(b, "/velocity_reference/bound_rad_s");
  b = six_joint_body();
  b["velocity_reference"]["bound_rad_s"] = {0.2, 0.2, -0.1, 0.2, 0.2, 0.2};
  expect_problem_refused(b, "/velocity_reference/bound_rad_s/2");
  b = six_joint_body();
  b["velocity_reference"]["time_constant_s"] = 0.0;
  expect_problem_refused(b, "/velocity_reference/time_constant_s");
  b = six_joint_body();
  b["velocity_reference"]["D"] = 1.0;  // D without M_s
  expect_problem_refused(b, "/velocity_reference/D");
  b = six_joint_body();
  b["options"] = {{"derivative_form", "jerk"}};
  expect_problem_refused(b, "/options/derivative_form");
  // control_rate on a torque problem without torque limits has nothing to weight.
  b = six_joint_body();
  b.erase("control");
  b.erase("velocity_reference");
  b["model"] = nullptr;
  b["limits"] = {{"velocity", {1, 1, 1, 1, 1, 1}}};
  b["options"] = {{"derivative_weight", 1e-3}, {"derivative_form", "control_rate"}};
  expect_problem_refused(b, "/options/derivative_form");
}

}  // namespace
