// The command line: every option documented with its unit and default, bad input refused with a
// clear message and a non-zero exit, and a real run of the binary.
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <regex>
#include <set>
#include <string>

#include <CLI/CLI.hpp>
#include <gtest/gtest.h>

#include "skystitch/exe/simulate_command.h"
#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

struct CommandResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

CommandResult run_binary(const std::string& args) {
  const std::string command = std::string(SKYSTITCH_BINARY) + " " + args + " 2>&1";
  CommandResult r;
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return r;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) r.output.append(buffer, n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

void collect_options(CLI::App* app, std::vector<const CLI::Option*>* out) {
  for (const CLI::Option* o : app->get_options()) out->push_back(o);
  for (CLI::App* sub : app->get_subcommands([](CLI::App*) { return true; })) {
    if (sub->get_name().empty()) collect_options(sub, out);  // option groups
  }
}

TEST(Cli, EverySimulateOptionStatesItsUnitAndDefault) {
  CLI::App app;
  SimulateCommandArgs args;
  CLI::App* sub = add_simulate_command(app, args);
  std::vector<const CLI::Option*> options;
  collect_options(sub, &options);
  ASSERT_GT(options.size(), 40u);
  // The unit closes the description in parentheses.
  const std::regex unit(R"(\((m|m/s|m/px|deg|s|ms|us|Hz|px|grey levels|fraction|fraction, 0\.\.1|count|integer|path|name|flag|CRF)\)$)");
  for (const CLI::Option* o : options) {
    const std::string name = o->get_name();
    if (name == "--help") continue;
    EXPECT_TRUE(std::regex_search(o->get_description(), unit)) << name << ": '" << o->get_description() << "'";
    if (o->get_expected_min() > 0 && !o->get_required()) {
      EXPECT_FALSE(o->get_default_str().empty()) << name << " has no default";
    }
  }
}

TEST(Cli, HelpListsEveryOption) {
  const CommandResult r = run_binary("simulate --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* name : {"--out", "--seconds", "--rows", "--overlap", "--path", "--wind", "--gps-error", "--time-offset",
                           "--terrain", "--objects", "--exposure-spread", "--noise", "--supersample", "--crf"}) {
    EXPECT_NE(r.output.find(name), std::string::npos) << name;
  }
  EXPECT_NE(run_binary("--help").output.find("simulate"), std::string::npos);
  EXPECT_NE(run_binary("--version").output.find("skystitch 0.1.0"), std::string::npos);
}

TEST(Cli, RefusesBadInputWithAClearMessage) {
  skystitch::testing::TempDir dir("cli");
  const std::string out = " --out " + dir.file("scene");
  struct Case {
    std::string args, expect;
  };
  for (const Case& c : std::vector<Case>{
           {"simulate --overlap 1.5" + out, "--overlap"},
           {"simulate --rows 0" + out, "--rows"},
           {"simulate --width 641" + out, "--width"},
           {"simulate --fps -3" + out, "--fps"},
           {"simulate --texture /no/such/texture.jpg" + out, "/no/such/texture.jpg"},
           {"simulate --terrain rocky" + out, "rocky"},
           {"simulate --seconds abc" + out, "--seconds"},
           {"simulate --path --rows 3" + out, "excludes"},
           {"simulate", "--out"},
           {"", "subcommand"},
       }) {
    const CommandResult r = run_binary(c.args);
    EXPECT_NE(r.exit_code, 0) << c.args;
    EXPECT_NE(r.output.find(c.expect), std::string::npos) << c.args << "\n" << r.output;
  }
  EXPECT_FALSE(std::filesystem::exists(dir.file("scene/scene.json")));
}

TEST(Cli, SimulatesATinySceneEndToEnd) {
  skystitch::testing::TempDir dir("cli_run");
  const CommandResult r = run_binary("simulate --rows 1 --cols 2 --width 96 --height 64 --seconds 0.2 --quiet --out " +
                           dir.file("scene"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("wrote 2 UAVs x 4 frames"), std::string::npos) << r.output;
  for (const char* f : {"scene.json", "camera.yaml", "uav00.mp4", "uav01.csv", "truth/uav01.csv", "truth/scene_truth.json"}) {
    EXPECT_TRUE(std::filesystem::exists(dir.file(std::string("scene/") + f))) << f;
  }
  // A second run into the same scene needs --force.
  const CommandResult again = run_binary("simulate --rows 1 --cols 1 --width 96 --height 64 --seconds 0.1 --quiet --out " +
                               dir.file("scene"));
  EXPECT_NE(again.exit_code, 0);
  EXPECT_NE(again.output.find("--force"), std::string::npos);
}

}  // namespace
}  // namespace skystitch
