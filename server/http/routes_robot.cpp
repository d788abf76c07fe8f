// /v1/robot: the simulated IRB140, its state, and the latched e-stop.
#include "http_internal.hpp"
#include "job_queue.hpp"
#include "optrack/api/robot_info.hpp"
#include "robot_node.hpp"
#include "robot_service.hpp"

namespace optrack::server::http::internal {

namespace {

nlohmann::json session_json(const std::string& id, const std::string& kind) {
  return nlohmann::json{{"id", id}, {"kind", kind}, {"job", "/v1/jobs/" + id}};
}

/// The robot's state as this node knows it. A node that does not own the robot reads the
/// running session from the database (its joints are the owner's to report) and names the owner.
nlohmann::json state_json(jobs::RobotService& robot) {
  const auto s = robot.snapshot();
  nlohmann::json j{{"mode", s.mode}, {"estop_latched", s.estop_latched}, {"sim_time_s", s.sim_time_s},
                   {"q", s.q}, {"qd", s.qd}};
  j["session"] = s.session_id ? session_json(*s.session_id, *s.session_kind) : nlohmann::json(nullptr);
  j["robot"] = robot.target().to_json();  // which robot this node's sessions drive
  jobs::RobotNode* node = robot.node();
  if (node == nullptr) return j;
  if (node->owner()) {
    j["owner"] = {{"node", node->options().node}, {"url", node->options().url}, {"here", true}};
    return j;
  }
  try {
    const auto owner = node->live_owner();
    j["owner"] = owner ? nlohmann::json{{"node", owner->node}, {"url", owner->url}, {"here", false}}
                       : nlohmann::json(nullptr);
    if (const auto rec = node->running_session(); rec && !s.estop_latched) {
      j["mode"] = "busy";
      j["session"] = session_json(rec->id, rec->kind);
    }
  } catch (const std::exception&) {
    j["owner"] = nullptr;  // storage trouble: what this node knows itself
  }
  return j;
}

}  // namespace

void add_robot_routes(Router& router, Context ctx) {
  router.add("GET", "/v1/robot", [](const httplib::Request&, httplib::Response& res) {
    write_json(res, 200, api::robot_info_json());
  });
  router.add("GET", "/v1/robot/state", [ctx](const httplib::Request&, httplib::Response& res) {
    write_json(res, 200, state_json(ctx.services.robot));
  });
  router.add("POST", "/v1/robot/state:estop",
             [ctx](const httplib::Request&, httplib::Response& res) {
               // Latched whatever the body or its content type (none, text, malformed JSON,
               // broken framing, too large): an e-stop is never refused for its form, so its
               // body is not even read.
               const auto out = jobs::latch_estop(ctx.services.queue, ctx.services.robot);
               nlohmann::json body = state_json(ctx.services.robot);
               body["estop_latched"] = true;  // this node's latch, whatever a reset did since
               body["estop_stored"] = out.stored;
               body["canceled_queued_jobs"] = out.canceled ? nlohmann::json(*out.canceled) : nlohmann::json(nullptr);
               // 200: the robot this node drives is stopped and the latch outlives a restart (in
               // the database, or in this node's latch file while the database is retried). A
               // node that does not own the robot answers 200 only once the database has it
               // (the owner hears it from there); else 503, the same members in the problem.
               const bool ok = out.stored == "database" || (out.stored == "local" && out.owner) ||
                               ctx.services.robot.node() == nullptr;
               if (ok) {
                 write_json(res, 200, body);
                 return;
               }
               nlohmann::json problem =
                   api::ProblemDetails{503, "estop_not_stored", "E-stop latched but not stored in the database",
                                       out.stored == "local"
                                           ? "latched on this node and kept in its latch file, the database "
                                             "retried; the node that owns the robot may not have it: e-stop "
                                             "on that node"
                                           : "latched on this node only, in memory (its latch file could not be "
                                             "written), the database retried: it is lost if this node stops "
                                             "first; e-stop again, or on the node that owns the robot",
                                       {}}
                       .to_json();
               for (const auto& [k, v] : body.items()) problem[k] = v;
               res.set_header("Retry-After", "1");
               res.status = 503;
               res.set_content(problem.dump(), "application/problem+json");
             },
             BodyUse::kIgnore);
  router.add("POST", "/v1/robot/state:reset",
             [ctx](const httplib::Request& req, httplib::Response& res) {
               (void)parse_empty_object_body(req);
               if (!jobs::reset_estop(ctx.services.queue, ctx.services.robot)) {
                 throw api::ApiError(409, "estop_not_latched", "No e-stop to reset",
                                     "the robot is not in e-stop");
               }
               write_json(res, 200, state_json(ctx.services.robot));
             });
}

}  // namespace optrack::server::http::internal
