// The fields of a JSON configuration (private to the library). A configuration lists its
// fields once, in a function for_each_field(config, f) that calls f(name, member) for each
// (config const when writing); writing sets j[name] = json_field_value(member), reading
// calls read_json_field. Reading is one checked read per field, shared by every object, so
// that a value of the wrong type or out of range is refused with the field's name instead
// of being converted: nlohmann's own get<int> would narrow 99999999999 to 1215752191 and 1.7
// to 1. A named enum (gfm/util/names.h) is read from its name and written as its name, so
// the files hold the same strings.
#pragma once

#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "gfm/util/error.h"
#include "gfm/util/names.h"

namespace gfm {

namespace json_detail {

template <typename T>
struct is_vector : std::false_type {};
template <typename E>
struct is_vector<std::vector<E>> : std::true_type {};

template <typename T>
void convert(const nlohmann::json& v, T& out, const std::string& what) {
  if constexpr (std::is_same_v<T, bool>) {
    if (!v.is_boolean()) throw InputError(what + " must be true or false");
    out = v.get<bool>();
  } else if constexpr (std::is_integral_v<T>) {
    const std::string range = " between " + std::to_string(std::numeric_limits<T>::min()) + " and " +
                              std::to_string(std::numeric_limits<T>::max());
    if (!v.is_number_integer()) throw InputError(what + " must be an integer" + range + " (got " + v.dump() + ")");
    bool fits;
    if (v.is_number_unsigned())
      fits = v.get<std::uint64_t>() <= static_cast<std::uint64_t>(std::numeric_limits<T>::max());
    else
      fits = v.get<std::int64_t>() >= static_cast<std::int64_t>(std::numeric_limits<T>::min()) &&
             (v.get<std::int64_t>() < 0 || static_cast<std::uint64_t>(v.get<std::int64_t>()) <=
                                               static_cast<std::uint64_t>(std::numeric_limits<T>::max()));
    if (!fits) throw InputError(what + " must be an integer" + range + " (got " + v.dump() + ")");
    out = v.is_number_unsigned() ? static_cast<T>(v.get<std::uint64_t>()) : static_cast<T>(v.get<std::int64_t>());
  } else if constexpr (std::is_floating_point_v<T>) {
    if (!v.is_number()) throw InputError(what + " must be a number (got " + v.dump() + ")");
    out = v.get<T>();
  } else if constexpr (std::is_enum_v<T>) {
    // A named enum (gfm/util/names.h) is read from one of its names, and refused with them.
    if (v.is_string())
      if (const std::optional<T> e = enum_from_name<T>(v.get<std::string>())) {
        out = *e;
        return;
      }
    throw InputError(what + " must be " + enum_name_list<T>("\"") + " (got " + v.dump() + ")");
  } else if constexpr (is_vector<T>::value) {
    if (!v.is_array()) throw InputError(what + " must be a list");
    T list(v.size());
    for (size_t i = 0; i < v.size(); ++i) convert(v[i], list[i], what + " entry " + std::to_string(i));
    out = std::move(list);
  } else {
    static_assert(std::is_same_v<T, std::string>, "read_json_field: unsupported type");
    if (!v.is_string()) throw InputError(what + " must be a string (got " + v.dump() + ")");
    out = v.get<std::string>();
  }
}

}  // namespace json_detail

// The JSON value of a field: a named enum by its name, anything else as nlohmann writes it.
template <typename T>
nlohmann::json json_field_value(const T& value) {
  if constexpr (std::is_enum_v<T>)
    return enum_name(value);
  else
    return value;
}

// Sets `out` from j[key] when the field is present; throws InputError naming `where` and the
// field when its value has the wrong type or does not fit `out`.
template <typename T>
void read_json_field(const nlohmann::json& j, const char* key, T& out, const std::string& where) {
  if (!j.contains(key)) return;
  json_detail::convert(j.at(key), out, where + ": field '" + key + "'");
}

}  // namespace gfm
