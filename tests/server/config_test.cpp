// Config precedence: defaults → file → environment → flags; errors name the setting.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "config.hpp"
#include "server_process.hpp"

using optrack::server::app::Config;
using optrack::server::app::ConfigError;
using optrack::server::app::load_config;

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
