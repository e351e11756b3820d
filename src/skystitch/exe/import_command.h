// `skystitch import`: the command-line front end of offline/importer.h.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

#include "skystitch/offline/importer.h"

namespace skystitch {

struct ImportCommandArgs {
  std::string source;
  std::string out_dir;
  bool quiet = false;
  ImportOptions options;
};
CLI::App* add_import_command(CLI::App& app, ImportCommandArgs& args);
int run_import_command(ImportCommandArgs& args);

}  // namespace skystitch
