// Config precedence: defaults → file → environment → flags; errors name the setting.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>

#include "config.hpp"
#include "server_process.hpp"

using optrack::server::app::Config;
using optrack::server::app::config_help;
using optrack::server::app::config_keys;
using optrack::server::app::config_value;
using optrack::server::app::ConfigError;
using optrack::server::app::load_config;

namespace {

// The fields of struct Config, read from its header: a field added there and not to the
// settings table fails the tests below.
std::vector<std::string> config_fields() {
  std::ifstream in(std::string(OPTRACK_SOURCE_DIR) + "/server/app/config.hpp");
  std::stringstream text;
  text << in.rdbuf();
  const std::string src = text.str();
  const auto begin = src.find("struct Config {");
  const auto end = src.find("};", begin);
  EXPECT_NE(begin, std::string::npos);
  std::vector<std::string> out;
  const std::string body = src.substr(begin, end - begin);
  const std::regex field(R"(\n\s+(?:std::string|int|long|bool|double)\s+(\w+)\s*(?:=[^;]*)?;)");
  for (std::sregex_iterator it(body.begin(), body.end(), field), e; it != e; ++it) {
    out.push_back((*it)[1]);
  }
  return out;
}

std::string example_file() { return std::string(OPTRACK_SOURCE_DIR) + "/server/app/optrackd.example.json"; }

}  // namespace

TEST(Config, DefaultsFileEnvironmentFlagsInOrder) {
  const auto dir = optrack::testing::temp_dir("cfg");
  const auto file = (dir / "c.json").string();
  std::ofstream(file) << R"({"port": 9001, "workers": 3, "db": "/tmp/from-file.db", "host": "127.0.0.2"})";
  ::setenv("OPTRACK_WORKERS", "5", 1);
  ::setenv("OPTRACK_DB", "/tmp/from-env.db", 1);
  Config c;
  std::string help;
  ASSERT_TRUE(load_config({"--config", file, "--db", "/tmp/from-flag.db"}, c, help));
  EXPECT_EQ(c.port, 9001);                  // file
  EXPECT_EQ(c.host, "127.0.0.2");           // file
  EXPECT_EQ(c.workers, 5);                  // env beats file
  EXPECT_EQ(c.db, "/tmp/from-flag.db");     // flag beats env
  EXPECT_EQ(c.read_timeout_s, 5);           // default
  ::unsetenv("OPTRACK_WORKERS");
  ::unsetenv("OPTRACK_DB");
  std::filesystem::remove_all(dir);
}

TEST(Config, BadValuesNameTheSetting) {
  Config c;
  std::string help;
  try {
    load_config({"--port", "70000"}, c, help);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("port"), std::string::npos);
  }
  EXPECT_THROW(load_config({"--no-such-flag", "1"}, c, help), ConfigError);
  EXPECT_THROW(load_config({"--workers"}, c, help), ConfigError);
  EXPECT_FALSE(load_config({"--help"}, c, help));
  for (const char* name : {"--host", "--port", "--db", "--workers", "--api-token", "OPTRACK_HOST",
                           "OPTRACK_PORT", "OPTRACK_DB", "OPTRACK_WORKERS", "OPTRACK_API_TOKEN"}) {
    EXPECT_NE(help.find(name), std::string::npos) << name;
  }
}

// A robot session's start deadline (docs/api.md: start_expired): 5 s unless set, by flag or
// environment, within [0, 3600] s; outside, refused naming the setting.
TEST(Config, RobotStartDeadline) {
  std::string help;
  Config c;
  ASSERT_TRUE(load_config({}, c, help));
  EXPECT_EQ(c.robot_start_deadline_s, 5.0);
  ASSERT_TRUE(load_config({"--robot-start-deadline-s", "0.25"}, c, help));
  EXPECT_EQ(c.robot_start_deadline_s, 0.25);
  ::setenv("OPTRACK_ROBOT_START_DEADLINE_S", "0", 1);
  Config from_env;
  const bool loaded = load_config({}, from_env, help);
  ::unsetenv("OPTRACK_ROBOT_START_DEADLINE_S");
  ASSERT_TRUE(loaded);
  EXPECT_EQ(from_env.robot_start_deadline_s, 0.0);
  for (const char* bad : {"-1", "3601", "soon", ""}) {
    Config d;
    try {
      load_config({"--robot-start-deadline-s", bad}, d, help);
      ADD_FAILURE() << bad << " taken";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("robot_start_deadline_s"), std::string::npos) << e.what();
    }
  }
}

TEST(Config, HelpListsEveryFieldWithFlagEnvironmentKeyAndDefault) {
  const auto fields = config_fields();
  ASSERT_GE(fields.size(), 19u);
  const std::string help = config_help();
  std::set<std::string> keys;
  for (const auto& k : config_keys()) keys.insert(k);
  const Config defaults;
  for (const auto& f : fields) {
    if (f == "config_file") {  // --config itself: a flag and a variable, not a key of the file
      EXPECT_NE(help.find("  --config FILE\n      env OPTRACK_CONFIG;"), std::string::npos);
      EXPECT_EQ(keys.count(f), 0u);
      continue;
    }
    if (keys.count(f) == 0) {
      ADD_FAILURE() << f << " is not a setting";
      continue;
    }
    std::string flag = "--" + f, env = "OPTRACK_" + f;
    for (auto& ch : flag) ch = ch == '_' ? '-' : ch;
    for (auto& ch : env) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
    // "  --flag SHAPE\n      env OPTRACK_FLAG, config key "key", default VALUE\n      meaning"
    const std::regex entry("\n  " + flag + " [^\n]+\n      env " + env + ", config key \"" + f +
                           "\", default [^\n]+\n      \\S[^\n]+\n");
    EXPECT_TRUE(std::regex_search(help, entry)) << f << " missing or incomplete in --help";
    const std::string value = config_value(defaults, f);
    if (!value.empty()) {
      EXPECT_NE(help.find("config key \"" + f + "\", default " + value + "\n"), std::string::npos)
          << f << ": the default shown is not Config{}'s " << value;
    }
  }
  EXPECT_EQ(keys.size() + 1, fields.size()) << "a setting that is no Config field";
  EXPECT_NE(help.find("stderr"), std::string::npos);  // where the log goes
  for (const auto& line : std::vector<std::string>{"--help", "X-Request-Id"}) {
    EXPECT_NE(help.find(line), std::string::npos) << line;
  }
}

TEST(Config, ExampleFileIsAcceptedAndEveryValueArrives) {
  std::ifstream in(example_file());
  ASSERT_TRUE(in) << example_file();
  const auto file = nlohmann::json::parse(in);
  // Every setting is in the example.
  for (const auto& key : config_keys()) EXPECT_TRUE(file.contains(key)) << key << " missing in the example";
  // Start from values unlike the example's, so that each one read is seen to arrive.
  Config c;
  c.host = "10.9.8.7";
  c.port = 1;
  c.db = "/nowhere.db";
  c.workers = 7;
  c.api_token = "x";
  c.allow_remote_without_token = true;
  c.http_threads = 3;
  c.max_body_bytes = 2048;
  c.read_timeout_s = c.write_timeout_s = c.keepalive_timeout_s = 99;
  c.max_sse_streams = 99;
  c.keepalive_max_requests = 99;
  c.queue_max = 99;
  c.lease_s = 99;
  c.robot_owner = false;
  c.robot_start_deadline_s = 99;
  c.max_attempts = 99;
  c.retention_h = 0.5;
  c.solver = "/no/solver";
  c.log_level = "error";
  c.log_format = "text";
  std::string help;
  ASSERT_TRUE(load_config({"--config", example_file()}, c, help));
  for (const auto& [key, value] : file.items()) {
    EXPECT_EQ(config_value(c, key), value.is_string() ? value.get<std::string>() : value.dump()) << key;
  }
  EXPECT_EQ(c.port, 8080);
  EXPECT_EQ(c.max_body_bytes, 8L << 20);
  EXPECT_EQ(c.log_format, "json");
  EXPECT_TRUE(c.api_token.empty());
  EXPECT_EQ(c.config_file, example_file());
}

TEST(Config, LogSettingsFromFileEnvironmentAndFlags) {
  const auto dir = optrack::testing::temp_dir("cfglog");
  const auto file = (dir / "c.json").string();
  std::ofstream(file) << R"({"log_level": "warn", "log_format": "json"})";
  Config c;
  std::string help;
  EXPECT_EQ(c.log_level, "info");
  EXPECT_EQ(c.log_format, "text");
  ASSERT_TRUE(load_config({"--config", file}, c, help));
  EXPECT_EQ(c.log_level, "warn");
  EXPECT_EQ(c.log_format, "json");
  ::setenv("OPTRACK_LOG_LEVEL", "debug", 1);
  ASSERT_TRUE(load_config({"--config", file, "--log-format=text"}, c, help));
  EXPECT_EQ(c.log_level, "debug");  // env beats file
  EXPECT_EQ(c.log_format, "text");  // flag beats file
  ::unsetenv("OPTRACK_LOG_LEVEL");
  try {
    load_config({"--log-level", "verbose"}, c, help);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("--log-level"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("debug|info|warn|error"), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_config({"--log-format", "xml"}, c, help), ConfigError);
  std::ofstream(file) << R"({"log_level": ["info"]})";
  EXPECT_THROW(load_config({"--config", file}, c, help), ConfigError);
  std::filesystem::remove_all(dir);
}

TEST(Config, TheRobotOverEgmFromTheNestedFileFormEnvironmentAndFlags) {
  const auto dir = optrack::testing::temp_dir("cfgegm");
  const auto file = (dir / "c.json").string();
  std::ofstream(file) << R"({"port": 9001, "robot": {"egm": {"host": "0.0.0.0", "port": 6511, "max_missed": 2,
                              "slack_s": 0.006, "connect_timeout_s": 30}}})";
  Config c;
  std::string help;
  EXPECT_TRUE(c.robot_egm_host.empty());  // the embedded robot by default
  ASSERT_TRUE(load_config({"--config", file}, c, help));
  EXPECT_EQ(c.robot_egm_host, "0.0.0.0");
  EXPECT_EQ(c.robot_egm_port, 6511);
  EXPECT_EQ(c.robot_egm_max_missed, 2);
  EXPECT_DOUBLE_EQ(c.robot_egm_slack_s, 0.006);
  EXPECT_DOUBLE_EQ(c.robot_egm_connect_timeout_s, 30.0);
  ::setenv("OPTRACK_ROBOT_EGM_PORT", "6512", 1);
  ASSERT_TRUE(load_config({"--config", file, "--robot-egm-host", "127.0.0.1"}, c, help));
  ::unsetenv("OPTRACK_ROBOT_EGM_PORT");
  EXPECT_EQ(c.robot_egm_port, 6512);        // env beats file
  EXPECT_EQ(c.robot_egm_host, "127.0.0.1");  // flag beats file
  // Each bad form is refused with the setting named.
  const auto refused = [&](const std::string& json, const std::string& expected) {
    std::ofstream(file) << json;
    Config bad;
    try {
      load_config({"--config", file}, bad, help);
      ADD_FAILURE() << json << ": no error";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << json << ": " << e.what();
    }
  };
  refused(R"({"robot": {"egm": {"host": "127.0.0.1", "port": 0}}})", "robot_egm_port");
  refused(R"({"robot": {"egm": {"host": "127.0.0.1", "port": 70000}}})", "[1, 65535]");
  refused(R"({"robot": {"egm": {"host": "127.0.0.1", "slack_s": 0}}})", "robot_egm_slack_s");
  refused(R"({"robot": {"egm": {"host": "127.0.0.1", "slack_s": 11}}})", "<= 10");
  refused(R"({"robot": {"egm": {"host": "127.0.0.1", "max_missed": -1}}})", "robot_egm_max_missed");
  refused(R"({"robot": {"egm": {"host": "127.0.0.1", "connect_timeout_s": 0}}})", "robot_egm_connect_timeout_s");
  refused(R"({"robot": {"egm": {"host": "127.0.0.1", "miss_limit": 3}}})", "unknown setting 'robot.egm.miss_limit'");
  refused(R"({"robot": {"egm": "127.0.0.1:6510"}})", "robot must be {\"egm\"");
  refused(R"({"robot": {"abb": {}}})", "robot must be {\"egm\"");
  refused(R"({"robot": {"egm": {"port": 6510}}, "robot_egm_port": 6511})", "both set");
  std::filesystem::remove_all(dir);
}
