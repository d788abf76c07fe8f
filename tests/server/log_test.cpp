// The server's logger on its own: text quoting, JSON that parses, levels, secrets redacted,
// the request id carried, and whole lines from many threads at once.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <vector>

#include "log.hpp"

using namespace optrack::server;  // log::...

namespace {

/// Sends the log to a temporary file for the test's lifetime; lines() reads it back.
class Capture {
 public:
  explicit Capture(log::Level level, log::Format format, std::vector<std::string> secrets = {}) {
    char name[] = "/tmp/optrack-log-test-XXXXXX";
    fd_ = mkstemp(name);
    path_ = name;
    log::configure({level, format, fd_, std::move(secrets)});
  }
  ~Capture() {
    log::configure({});
    close(fd_);
    std::remove(path_.c_str());
  }
  std::vector<std::string> lines() const {
    std::ifstream in(path_);
    std::vector<std::string> out;
    for (std::string line; std::getline(in, line);) out.push_back(line);
    return out;
  }

 private:
  int fd_ = -1;
  std::string path_;
};

TEST(Log, TextLineKeyValueWithQuotingOnlyWhereNeeded) {
  Capture cap(log::Level::kInfo, log::Format::kText);
  log::Line(log::Level::kInfo, "http")
      .field("plain", "/v1/jobs/{id}")
      .field("empty", "")
      .field("space", "a b")
      .field("quote", "say \"hi\"")
      .field("eq", "wait=30")
      .field("newline", "one\ntwo")
      .field("bytes", std::string("\x01\xff", 2))
      .field("n", 42)
      .field("ms", 0.0414)
      .field("ok", true)
      .field("nan", std::nan(""));
  const auto lines = cap.lines();
  ASSERT_EQ(lines.size(), 1u);
  const std::string& l = lines[0];
  ASSERT_GT(l.size(), 24u);
  EXPECT_EQ(l[10], 'T');
  EXPECT_EQ(l[23], 'Z');
  EXPECT_EQ(l.substr(24),
            " INFO http plain=/v1/jobs/{id} empty=\"\" space=\"a b\" quote=\"say \\\"hi\\\"\" "
            "eq=\"wait=30\" newline=\"one\\ntwo\" bytes=\"\\x01\\xff\" n=42 ms=0.041 ok=true nan=nan");
}

TEST(Log, JsonLinesParseBackToTheValues) {
  Capture cap(log::Level::kDebug, log::Format::kJson);
  const std::string awkward = "tab\t \"q\" \\ \x01 caf\xc3\xa9 \xe2\x82\xac";
  log::Line(log::Level::kDebug, "job").field("s", awkward).field("n", -7).field("x", 1.5)
      .field("b", false).field("nan", std::nan("")).field("big", -1e300);
  log::Line(log::Level::kWarn, "job").field("bad_utf8", std::string("a\xff\xc3z", 4));
  const auto lines = cap.lines();
  ASSERT_EQ(lines.size(), 2u);
  const auto j = nlohmann::json::parse(lines[0]);
  EXPECT_EQ(j["level"], "debug");
  EXPECT_EQ(j["event"], "job");
  EXPECT_TRUE(j["ts"].is_string());
  EXPECT_EQ(j["s"], awkward);
  EXPECT_EQ(j["n"], -7);
  EXPECT_EQ(j["x"], 1.5);
  EXPECT_EQ(j["b"], false);
  EXPECT_TRUE(j["nan"].is_null());
  EXPECT_EQ(j["big"], -1e300);
  const auto k = nlohmann::json::parse(lines[1]);  // bytes that are not UTF-8 do not break it
  EXPECT_EQ(k["level"], "warn");
  EXPECT_EQ(k["bad_utf8"], "a\xef\xbf\xbd\xef\xbf\xbdz");
}

TEST(Log, LevelsBelowTheConfiguredOneAreDropped) {
  Capture cap(log::Level::kWarn, log::Format::kText);
  EXPECT_FALSE(log::enabled(log::Level::kInfo));
  EXPECT_TRUE(log::enabled(log::Level::kError));
  log::Line(log::Level::kDebug, "x").field("a", 1);
  log::Line(log::Level::kInfo, "x").field("a", 2);
  log::Line(log::Level::kWarn, "x").field("a", 3);
  log::Line(log::Level::kError, "x").field("a", 4);
  const auto lines = cap.lines();
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0].substr(24), " WARN x a=3");
  EXPECT_EQ(lines[1].substr(24), " ERROR x a=4");
  EXPECT_EQ(log::parse_level("warn"), log::Level::kWarn);
  EXPECT_FALSE(log::parse_level("WARN"));
  EXPECT_EQ(log::parse_format("json"), log::Format::kJson);
  EXPECT_FALSE(log::parse_format("yaml"));
}

TEST(Log, SecretsAreRedactedInEveryFormat) {
  const std::string secret = "s3cr\"et-\\token";
  for (const auto format : {log::Format::kText, log::Format::kJson}) {
    Capture cap(log::Level::kInfo, format, {secret});
    log::Line(log::Level::kInfo, "http").field("path", "/v1/jobs/" + secret + "/x/" + secret);
    const auto lines = cap.lines();
    ASSERT_EQ(lines.size(), 1u);
    EXPECT_EQ(lines[0].find("s3cr"), std::string::npos) << lines[0];
    EXPECT_NE(lines[0].find("/v1/jobs/[redacted]/x/[redacted]"), std::string::npos) << lines[0];
  }
}

TEST(Log, RequestIdOfTheThreadIsCarried) {
  Capture cap(log::Level::kInfo, log::Format::kText);
  log::set_request_id("abc123");
  log::Line(log::Level::kInfo, "job").field("state", "queued");
  std::thread([] { log::Line(log::Level::kInfo, "job").field("state", "running"); }).join();
  log::set_request_id({});
  log::Line(log::Level::kInfo, "job").field("state", "done");
  const auto lines = cap.lines();
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[0].substr(24), " INFO job state=queued rid=abc123");
  EXPECT_EQ(lines[1].substr(24), " INFO job state=running");
  EXPECT_EQ(lines[2].substr(24), " INFO job state=done");
}

TEST(Log, ManyThreadsWriteWholeLines) {
  Capture cap(log::Level::kInfo, log::Format::kJson);
  constexpr int kThreads = 8, kLines = 2000;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([t] {
      const std::string pad(static_cast<size_t>(50 + t * 40), 'p');
      for (int i = 0; i < kLines; ++i) log::Line(log::Level::kInfo, "x").field("t", t).field("i", i).field("pad", pad);
    });
  }
  for (auto& th : threads) th.join();
  const auto lines = cap.lines();
  ASSERT_EQ(lines.size(), static_cast<size_t>(kThreads * kLines));
  std::vector<int> next(kThreads, 0);
  for (const auto& line : lines) {
    const auto j = nlohmann::json::parse(line, nullptr, false);
    ASSERT_TRUE(j.is_object()) << line;
    const int t = j["t"];
    EXPECT_EQ(j["i"], next[static_cast<size_t>(t)]++);  // each thread's lines in its order
  }
}

}  // namespace
