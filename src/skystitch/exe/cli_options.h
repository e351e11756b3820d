// Helpers for the subcommands' options: enum options through their name tables (util/enum_names.h),
// so that no command keeps its own string-to-enum table, and validators CLI11 lacks.
#pragma once

#include <cstddef>
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "skystitch/util/enum_names.h"
#include "skystitch/util/options.h"

namespace skystitch {

// Turns one of the names of `table` into the value CLI11 then parses into the enum; any other text
// is refused with the list of names.
template <class E, size_t N>
CLI::Validator enum_name_transformer(const EnumName<E> (&table)[N]) {
  std::string names;
  for (const EnumName<E>& e : table) names += (names.empty() ? "" : ", ") + std::string(e.name);
  return CLI::Validator(
      [&table, names](std::string& text) -> std::string {
        for (const EnumName<E>& e : table) {
          if (text != e.name) continue;
          text = std::to_string(static_cast<long long>(e.value));
          return {};
        }
        return "'" + text + "' is not one of: " + names;
      },
      "{" + names + "}");
}

// An option whose value is one of the names of `table`, written straight into `value`; its default
// shown is the name of the value it holds now.
template <class E, size_t N>
CLI::Option* add_enum_option(CLI::App* app, const std::string& flag, E& value, const EnumName<E> (&table)[N],
                             const std::string& description) {
  return app->add_option(flag, value, description)
      ->transform(enum_name_transformer(table))
      ->default_str(enum_name(table, value));
}

// An even whole number (4:2:0 video needs even frame sides).
inline const CLI::Validator kEvenNumber(
    [](std::string& text) -> std::string {
      try {
        size_t used = 0;
        const long long v = std::stoll(text, &used);
        if (used == text.size() && v % 2 == 0) return {};
      } catch (const std::exception&) {
      }
      return "Value " + text + " is not an even whole number";
    },
    "EVEN");

// Prints every problem of a command's options, one per line, and returns the exit code 2.
inline int report_option_problems(const std::string& command, const OptionProblems& problems) {
  std::fprintf(stderr, "skystitch %s: error: invalid options (see --help):\n", command.c_str());
  for (const OptionProblem& p : problems.list()) std::fprintf(stderr, "  %s\n", p.text().c_str());
  return 2;
}

}  // namespace skystitch
