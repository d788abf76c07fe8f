// Identification requests and bars (api/identification_json, docs/formats.md §5): the
// findings of fuzz/identification_json_fuzz, kept as regression tests.
#include "optrack/api/identification_json.hpp"

#include <gtest/gtest.h>

#include <string>

#include "optrack/sim/bar.hpp"

namespace {

using nlohmann::json;
using optrack::api::ValidationError;

void expect_refused(const json& bar, const std::string& pointer) {
  try {
    (void)optrack::api::parse_bar_json(bar);
    ADD_FAILURE() << "accepted: " << bar.dump();
  } catch (const ValidationError& e) {
    ASSERT_FALSE(e.errors().empty());
    EXPECT_EQ(e.errors()[0].pointer, pointer) << e.what();
  }
}

// The centre line's dense arc-length table has a row every 0.05 mm: a bar 53 m long took
// seconds to validate (fuzz corpus file bar_53m.json), one of 1e6 m overflowed the row count.
TEST(BarJson, RefusesACenterLineLongerThanTenMetres) {
  expect_refused(json::parse(R"({"name": "my bar", "centerline_m": [[0.45, -0.2, 0.35], [0.5, 0.0, 53.0],
                                 [0.45, 0.2, 0.34]], "radius_m": 0.01})"), "/bar");
  expect_refused(json::parse(R"({"centerline_m": [[0, 0, 0], [1e6, 0, 0]]})"), "/bar");
  expect_refused(json::parse(R"({"centerline_m": [[-1e300, 0, 0], [1e300, 0, 0]]})"), "/bar");
  // Through the request, with the request's pointer.
  try {
    (void)optrack::api::parse_identification_request(
        json::parse(R"({"bar": {"centerline_m": [[0, 0, 0], [0, 11, 0]]}})"));
    ADD_FAILURE() << "accepted an 11 m bar";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.errors()[0].pointer, "/bar") << e.what();
  }
}

TEST(BarJson, TakesTheDocumentedBarsUpToTenMetres) {
  const auto bar = optrack::api::parse_bar_json(json::parse(
      R"({"name": "my bar", "centerline_m": [[0.45, -0.2, 0.35], [0.5, 0.0, 0.35], [0.45, 0.2, 0.35]],
          "radius_m": 0.01, "friction": 0.2,
          "approach": {"start_m": [0.42, -0.2, 0.34], "search_direction": [1, 0, 0]}})"));
  EXPECT_EQ(bar.centerline_m.size(), 3u);
  EXPECT_NO_THROW((void)optrack::api::parse_bar_json(json::parse(R"({"centerline_m": [[0, 0, 0], [9.5, 0, 0]]})")));
  for (const char* preset : {"preset:paper", "preset:straight", "preset:s-curve", "preset:arc"}) {
    EXPECT_NO_THROW((void)optrack::api::parse_bar_json(json(preset))) << preset;
  }
}

}  // namespace

namespace {

// Slides slower than 0.01 m/s are refused (docs/formats.md §5.2): at 4 mm/s the true contact
// force reached 4.5 times its reference while the controller measured the reference. Faster
// than 0.05 m/s the probe lost the bar (0.07 m/s: s-curve covered to 86 %, "completed").
TEST(IdentificationJson, RefusesSlidesSlowerOrFasterThanTheControllerIsSafeFor) {
  for (double v : {0.0, 0.004, 0.009999, 0.050001, 0.07, 0.2}) {
    try {
      (void)optrack::api::parse_identification_request(json{{"speed_m_s", v}});
      ADD_FAILURE() << "accepted " << v;
    } catch (const ValidationError& e) {
      ASSERT_FALSE(e.errors().empty());
      EXPECT_EQ(e.errors()[0].pointer, "/speed_m_s") << e.what();
    }
  }
  for (double v : {0.01, 0.02, 0.05}) {
    EXPECT_EQ(optrack::api::parse_identification_request(json{{"speed_m_s", v}}).speed_m_s, v);
  }
}

}  // namespace

namespace {

// Names and labels are bounded (docs/formats.md §1: 4096 bytes): a 7 MB path name was taken and
// made the default path list 14 MB.
TEST(IdentificationJson, RefusesNamesLongerThan4096Bytes) {
  EXPECT_EQ(optrack::api::parse_identification_request(json{{"name", std::string(4096, 'x')}}).name.size(), 4096u);
  try {
    (void)optrack::api::parse_identification_request(json{{"name", std::string(4097, 'x')}});
    ADD_FAILURE() << "accepted a 4097-byte name";
  } catch (const ValidationError& e) {
    ASSERT_FALSE(e.errors().empty());
    EXPECT_EQ(e.errors()[0].pointer, "/name") << e.what();
  }
}

}  // namespace

namespace {

// Bars the method cannot follow are refused at submission (outside check oc13): an exactly
// vertical bar was accepted and its job failed 500 internal_error (the derived approach has no
// side to come from); a steep one slid 597 s off the bar. The slide is horizontal and the
// vertical force loop follows the height at most at max_correction_speed_m_s (0.02 m/s), so a
// bar rising more steeply than atan(0.02 / speed) is refused: 45 deg at 0.02 m/s, 21.8 deg at
// 0.05 m/s.
TEST(IdentificationJson, RefusesBarsTooSteepForTheSlide) {
  expect_refused(json::parse(R"({"centerline_m": [[0.5, 0, 0.2], [0.5, 0, 0.6]]})"), "/bar/centerline_m");
  expect_refused(json::parse(R"({"centerline_m": [[0.5, 0, 0.2], [0.5, 0.1, 0.2]],
                                 "approach": {"start_m": [0.48, 0, 0.19], "search_direction": [0, 0, 1]}})"),
                 "/bar/approach/search_direction");
  const auto refused = [](const json& request, const std::string& says = "deg from the horizontal") {
    try {
      (void)optrack::api::parse_identification_request(request);
      ADD_FAILURE() << "accepted " << request.dump();
    } catch (const ValidationError& e) {
      ASSERT_FALSE(e.errors().empty());
      EXPECT_EQ(e.errors()[0].pointer, "/bar/centerline_m") << e.what();
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  };
  refused(json::parse(R"({"bar": {"centerline_m": [[0.5, 0, 0.2], [0.5, 0, 0.6]]}})"), "must not start vertical");
  refused(json::parse(R"({"bar": {"centerline_m": [[0.5, 0, 0.2], [0.5, 0.05, 0.6]]}})"));
  refused(json::parse(R"({"bar": {"centerline_m": [[0.5, 0, 0.2], [0.5, 0.0001, 0.6]]}})"));
  // 30 deg: within the 45 deg of 0.02 m/s, beyond the 21.8 deg of 0.05 m/s.
  const json rising = json::parse(R"({"centerline_m": [[0.5, -0.1, 0.3], [0.5, 0.1, 0.41547]]})");
  EXPECT_NO_THROW((void)optrack::api::parse_identification_request(json{{"bar", rising}, {"speed_m_s", 0.02}}));
  refused(json{{"bar", rising}, {"speed_m_s", 0.05}});
  for (const char* preset : {"preset:paper", "preset:straight", "preset:s-curve", "preset:arc"}) {
    EXPECT_NO_THROW((void)optrack::api::parse_identification_request(json{{"bar", preset}, {"speed_m_s", 0.05}}))
        << preset;
  }
}

}  // namespace

namespace {

// The request, the bar object and its approach are strict (docs/api.md, "Strict objects"): a
// misspelt member is refused at its pointer, naming the known ones, not left at its default
// (outside check oc14 on the tracking request; "force": 50 would slide at 10 N).
TEST(IdentificationJson, UnknownMembersAreRefusedNamingTheKnownOnes) {
  const auto refused = [](const json& request, const std::string& pointer, const std::string& known) {
    try {
      (void)optrack::api::parse_identification_request(request);
      ADD_FAILURE() << "accepted: " << request.dump();
    } catch (const ValidationError& e) {
      ASSERT_EQ(e.errors().size(), 1u) << e.what();
      EXPECT_EQ(e.errors()[0].pointer, pointer) << e.what();
      EXPECT_NE(e.errors()[0].message.find("unknown member"), std::string::npos) << e.what();
      EXPECT_NE(e.errors()[0].message.find(known), std::string::npos) << e.what();
    }
  };
  refused(json::parse(R"({"force": 50})"), "/force", "force_N");
  refused(json::parse(R"({"speed": 0.05, "seed": 2})"), "/speed", "speed_m_s");
  refused(json::parse(R"({"bar": {"centerline_m": [[0.45, -0.2, 0.35], [0.5, 0.0, 0.35]], "radius": 0.02}})"),
          "/bar/radius", "radius_m");
  refused(json::parse(R"({"bar": {"centerline_m": [[0.45, -0.2, 0.35], [0.5, 0.0, 0.35]],
                                  "approach": {"start_m": [0.42, -0.2, 0.34], "search_direction": [1, 0, 0],
                                               "slide": [0, 1, 0]}}})"),
          "/bar/approach/slide", "slide_direction");
  // An RFC 6901 pointer for a name with / and ~ in it.
  refused(json{{"a/b~c", 1}}, "/a~1b~0c", "force_N");
  // Known members, and null ones, still pass.
  EXPECT_NO_THROW((void)optrack::api::parse_identification_request(
      json::parse(R"({"bar": "preset:paper", "force_N": 10, "vertical_force_N": null, "speed_m_s": 0.02,
                      "seed": 1, "name": "x"})")));
}

}  // namespace
