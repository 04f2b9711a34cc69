// Enums that configuration files and command lines name by strings (the mass matrix, the
// optimizer, the ground truth of training). Each lists its values with their names once, in
// a specialization of EnumNames; its to_string, its parse, the names that an option accepts
// and the values that an error message offers all come from that list, so that a file
// written by one build is read by the next with the same names.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "gfm/util/error.h"

namespace gfm {

// Specialized for each named enum E, e.g.
//   template <> struct EnumNames<MassType> {
//     static constexpr const char* what = "mass matrix type";  // for "unknown <what> 'x'"
//     static constexpr EnumName<MassType> values[] = {{MassType::Lumped, "lumped"}, ...};
//   };
template <typename E>
struct EnumNames;

template <typename E>
struct EnumName {
  E value;
  const char* name;
};

// The name of a value ("" for a value outside the list, which no named enum holds).
template <typename E>
const char* enum_name(E value) {
  for (const EnumName<E>& v : EnumNames<E>::values)
    if (v.value == value) return v.name;
  return "";
}

// The value of that name, if any (names are matched exactly).
template <typename E>
std::optional<E> enum_from_name(const std::string& name) {
  for (const EnumName<E>& v : EnumNames<E>::values)
    if (name == v.name) return v.value;
  return std::nullopt;
}

// Every name, in the list's order (for CLI::IsMember).
template <typename E>
std::vector<std::string> enum_names() {
  std::vector<std::string> out;
  for (const EnumName<E>& v : EnumNames<E>::values) out.emplace_back(v.name);
  return out;
}

// "a or b", "a, b or c": the names for a message, each between two `quote`s.
template <typename E>
std::string enum_name_list(const std::string& quote = "") {
  const std::vector<std::string> names = enum_names<E>();
  std::string out;
  for (size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += i + 1 == names.size() ? " or " : ", ";
    out += quote + names[i] + quote;
  }
  return out;
}

// The value of that name; throws InputError "unknown <what> 'name' (expected a or b)".
template <typename E>
E enum_parse(const std::string& name) {
  if (const std::optional<E> v = enum_from_name<E>(name)) return *v;
  throw InputError("unknown " + std::string(EnumNames<E>::what) + " '" + name + "' (expected " + enum_name_list<E>() +
                   ")");
}

}  // namespace gfm
