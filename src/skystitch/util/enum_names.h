// One table per enum of the names the outputs and the command line use for its values
// (frames.jsonl's "fused", --blend feather): the enum's name function and the CLI's
// transformer both read it, so a value is spelled in one place.
#pragma once

#include <cstddef>
#include <map>
#include <string>

namespace skystitch {

template <class E>
struct EnumName {
  E value;
  const char* name;
};

// The name of `value` in `table`; "?" for a value the table lacks (a broken contract).
template <class E, size_t N>
const char* enum_name(const EnumName<E> (&table)[N], E value) {
  for (const EnumName<E>& e : table)
    if (e.value == value) return e.name;
  return "?";
}

// name -> value, for the command line (CLI::CheckedTransformer).
template <class E, size_t N>
std::map<std::string, E> enum_map(const EnumName<E> (&table)[N]) {
  std::map<std::string, E> out;
  for (const EnumName<E>& e : table) out.emplace(e.name, e.value);
  return out;
}

}  // namespace skystitch
