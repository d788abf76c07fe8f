// Request bodies' reading (server/http/http_common.cpp, parse_json_text): the plain reader
// gives the document nlohmann gives, to the byte of its dump and the type of every number,
// and every body it does not take itself is nlohmann's, with nlohmann's errors.
#include "http_internal.hpp"  // first: includes Eigen before httplib

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

namespace {

namespace internal = optrack::server::http::internal;
using optrack::api::ApiError;

// nlohmann's reading of a body: the reference the reader must match.
nlohmann::json reference(const std::string& text) { return nlohmann::json::parse(text); }

// Dump with the numbers' types spelled out (nlohmann's == takes 1 and 1.0 as equal).
std::string typed(const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::object: {
      std::string s = "{";
      for (const auto& [k, v] : j.items()) s += k + ":" + typed(v) + ",";
      return s + "}";
    }
    case nlohmann::json::value_t::array: {
      std::string s = "[";
      for (const auto& v : j) s += typed(v) + ",";
      return s + "]";
    }
    case nlohmann::json::value_t::number_integer: return "i" + j.dump();
    case nlohmann::json::value_t::number_unsigned: return "u" + j.dump();
    case nlohmann::json::value_t::number_float: return "f" + j.dump();
    default: return j.dump();
  }
}

TEST(JsonBody, PlainBodiesAreNlohmannsDocuments) {
  const std::vector<std::string> bodies = {
      R"({"q": [[0.5, -0.25], [1e-3, 2E+5]], "model": {"inertia": [[1, 0.1], [0.1, 0.5]]}})",
      R"({"limits": {"torque_min": [-2, -1], "torque_max": [2, 1.5]}, "flag": true, "none": null, "f": false})",
      " \t\r\n[1, -1, 0, -0, 0.0, -0.0, 123456789012345678, -123456789012345678, 1.7976931348623157e308] \n",
      "[1234567890123456789, -1234567890123456789, 18446744073709551615, 18446744073709551616, -9223372036854775809]",
      R"(["", "a b", "x=1;y", "{}[]:,", 5e-324, 2.2250738585072014e-308, 4.9e-324, 1e-400, 0.1e1, 1E0])",
      "{}", "[]", "[[]]", "[{}]", "{\"a\":{}}", "0", "-5", "3.25", "\"s\"", "true", "null",
  };
  for (const auto& b : bodies) {
    EXPECT_EQ(typed(internal::parse_json_text(b)), typed(reference(b))) << b;
    EXPECT_EQ(internal::parse_json_text(b).dump(), reference(b).dump()) << b;
  }
  // Random numbers as Python's json.dumps and C's %.17g write them: the same doubles.
  std::mt19937_64 rng(3);
  std::string many = "[";
  for (int i = 0; i < 2000; ++i) {
    const double v = std::ldexp(std::uniform_real_distribution<double>(-1, 1)(rng), static_cast<int>(rng() % 200) - 100);
    char buf[40];
    std::snprintf(buf, sizeof buf, i % 2 ? "%.17g" : "%.6e", v);
    many += (i ? "," : "") + std::string(buf);
  }
  many += "]";
  const auto a = internal::parse_json_text(many), r = reference(many);
  ASSERT_EQ(a.size(), r.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].type(), r[i].type()) << i;
    ASSERT_EQ(std::bit_cast<uint64_t>(a[i].get<double>()), std::bit_cast<uint64_t>(r[i].get<double>())) << a[i] << " " << i;
  }
}

TEST(JsonBody, OtherBodiesAreNlohmannsToo) {
  // Escapes, non-ASCII text, BOM: read by nlohmann (the same documents).
  for (const std::string b : {R"({"a\"b": "\u00e9\n"})", "{\"caf\xc3\xa9\": \"\xe2\x82\xac\"}", "\xef\xbb\xbf{\"a\": 1}",
                              R"(["\/", "\\"])", "[\"del\x7f\"]"}) {
    EXPECT_EQ(typed(internal::parse_json_text(b)), typed(reference(b))) << b;
  }
  // Malformed: nlohmann's messages, whatever the reader met first.
  for (const std::string b : {"{\"q\": [1, 2", "[01]", "[1.]", "[.5]", "[-]", "[1e]", "[+1]", "{\"a\" 1}", "{\"a\":1,}",
                              "[1,]", "[1 2]", "tru", "nul", "[\"a]", "{1: 2}", "[1]x", " ", "[\"tab\there\"]", "1e400",
                              "[-1e400]", "{\"a\":1}{"}) {
    std::string detail;
    try {
      (void)internal::parse_json_text(b);
      ADD_FAILURE() << "read: " << b;
    } catch (const ApiError& e) {
      EXPECT_EQ(e.problem().status, 400) << b;
      EXPECT_EQ(e.problem().code, "malformed_json") << b;
      detail = e.problem().detail;
    }
    std::string expected;
    try {
      (void)reference(b);
    } catch (const nlohmann::json::exception& e) {
      expected = e.what();
    }
    ASSERT_FALSE(expected.empty()) << b;
    // The detail is nlohmann's message without its "[json.exception.…] " tag.
    EXPECT_NE(expected.find(detail), std::string::npos) << b << ": " << detail << " / " << expected;
    EXPECT_FALSE(detail.empty()) << b;
  }
  // BodyParser's own refusals: duplicate names and nesting deeper than 32, also inside
  // bodies the reader would otherwise take.
  const auto detail_of = [](const std::string& b) {
    try {
      (void)internal::parse_json_text(b);
    } catch (const ApiError& e) {
      return e.problem().detail;
    }
    return std::string("read");
  };
  EXPECT_EQ(detail_of(R"({"a": 1, "b": [2], "a": 3})"), "duplicate name \"a\" in an object");
  EXPECT_EQ(detail_of(std::string(33, '[') + std::string(33, ']')), "nesting deeper than 32");
  EXPECT_EQ(detail_of(std::string(32, '[') + std::string(32, ']')), "read");
  // A duplicate after a syntax error: the syntax error, as nlohmann meets it first.
  EXPECT_NE(detail_of(R"({"a": 01, "a": 3})"), "duplicate name \"a\" in an object");
}

}  // namespace
