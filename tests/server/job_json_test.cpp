// The job view written as text (server/http/job_json.*): the bytes nlohmann writes for the
// view built as a JSON object (the way the server built it before), for every state and with
// and without the optional members; the timestamps those of gmtime_r; and the cache of
// terminal jobs' bodies, which a purge empties.
#include "http_internal.hpp"  // first: includes Eigen before httplib

#include "job_json.hpp"

#include <gtest/gtest.h>

#include <ctime>

namespace {

using optrack::server::storage::JobRecord;
using optrack::server::storage::JobState;
namespace internal = optrack::server::http::internal;

std::string gmtime_text(int64_t ms) {
  const std::time_t secs = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1,
                tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(ms % 1000));
  return buf;
}

// The view as an object, member by member (the reference the text must equal once dumped).
nlohmann::json reference_view(const JobRecord& j) {
  const bool succeeded = j.state == JobState::kSucceeded;
  nlohmann::json out{{"id", j.id},
                     {"kind", j.kind},
                     {"state", optrack::server::storage::to_string(j.state)},
                     {"done", j.terminal()},
                     {"attempt", j.attempt},
                     {"max_attempts", j.max_attempts},
                     {"cancel_requested", j.cancel_requested},
                     {"created_at", gmtime_text(j.created_ms)},
                     {"updated_at", gmtime_text(j.updated_ms)}};
  out["progress"] = j.progress_json ? nlohmann::json::parse(*j.progress_json)
                                    : nlohmann::json{{"fraction", succeeded ? 1.0 : 0.0},
                                                     {"phase", optrack::server::storage::to_string(j.state)},
                                                     {"iteration", 0}};
  if (succeeded) out["progress"]["fraction"] = 1.0;
  out["started_at"] = j.started_ms ? nlohmann::json(gmtime_text(*j.started_ms)) : nlohmann::json(nullptr);
  out["finished_at"] = j.finished_ms ? nlohmann::json(gmtime_text(*j.finished_ms)) : nlohmann::json(nullptr);
  if (j.error_json) out["error"] = nlohmann::json::parse(*j.error_json);
  if (j.summary_json) out["summary"] = nlohmann::json::parse(*j.summary_json);
  if (j.path_id) out["path_id"] = *j.path_id;
  const std::string resource = internal::kind_collection(j.kind) + "/" + j.id;
  out["links"] = {{"self", "/v1/jobs/" + j.id},
                  {"resource", resource},
                  {"events", "/v1/jobs/" + j.id + "/events"}};
  if (!j.terminal()) out["links"]["cancel"] = "/v1/jobs/" + j.id + ":cancel";
  if (succeeded) out["links"]["result"] = resource;
  return out;
}

TEST(JobJson, TextIsTheBytesOfTheObjectView) {
  JobRecord base;
  base.id = "0f8e2b7c-1d2a-4c3b-9e8f-7a6b5c4d3e2f";
  base.kind = "optimisation";
  base.attempt = 1;
  base.max_attempts = 3;
  base.request_json = "{}";
  base.created_ms = 1765969200123;
  base.updated_ms = 1765969201999;
  int cases = 0;
  for (const JobState state : optrack::server::storage::kJobStates) {
    for (int variant = 0; variant < 4; ++variant) {
      JobRecord j = base;
      j.state = state;
      j.kind = variant == 3 ? "tracking" : "optimisation";
      j.cancel_requested = variant == 2;
      if (variant >= 1) j.progress_json = R"({"fraction":0.25,"iteration":7,"phase":"solving"})";
      if (variant >= 1) j.started_ms = base.created_ms + 5;
      if (j.terminal()) j.finished_ms = base.created_ms + 1005;
      if (variant == 2) j.path_id = "5a4b3c2d-0000-4000-8000-000000000001";
      if (variant >= 2 && state == JobState::kSucceeded) {
        j.summary_json = R"({"grid_points":2000,"method":"reachability","status":"optimal","traverse_time_s":1.2345678901234567})";
      }
      if (variant >= 2 && state == JobState::kFailed) {
        // Unsorted keys, as the rescuer's SQL literal writes them, and a non-ASCII detail.
        j.error_json = R"({"type":"about:blank","title":"Interrupted","status":500,"code":"interrupted","detail":"\u00e9t\u00e9 \"quoted\""})";
      }
      EXPECT_EQ(internal::job_json_text(j), reference_view(j).dump())
          << optrack::server::storage::to_string(state) << " variant " << variant;
      ++cases;
    }
  }
  EXPECT_EQ(cases, 24);
}

TEST(JobJson, TimestampsAreThoseOfGmtime) {
  for (int64_t ms : {int64_t{0}, int64_t{999}, int64_t{951782400000}, int64_t{951868799999},
                     int64_t{4102444800000}, int64_t{253402300799999}, int64_t{1765969200123}}) {
    EXPECT_EQ(internal::rfc3339(ms), gmtime_text(ms)) << ms;
  }
  // Every day over four centuries' leap rules (1970 .. 2400), at an odd time of day.
  for (int64_t day = 0; day < 156000; day += 7) {
    const int64_t ms = day * 86400000 + 45296789;
    ASSERT_EQ(internal::rfc3339(ms), gmtime_text(ms)) << ms;
  }
}

TEST(JobJson, BodyCacheForgetsEverythingAtAPurge) {
  internal::JobBodyCache cache(2);
  cache.insert("a", "A", 0);
  ASSERT_TRUE(cache.find("a", 0));
  EXPECT_EQ(*cache.find("a", 0), "A");
  EXPECT_FALSE(cache.find("a", 1)) << "a purge happened: nothing read before it is served";
  cache.insert("b", "B", 0);  // read before the purge, inserted after it
  EXPECT_FALSE(cache.find("b", 1));
  EXPECT_FALSE(cache.find("a", 0)) << "a request older than the purge finds nothing either";
  cache.insert("b", "B", 1);
  cache.insert("c", "C", 1);
  cache.insert("d", "D", 1);  // bounded
  EXPECT_TRUE(cache.find("d", 1));
}

}  // namespace
