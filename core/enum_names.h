// An enum's names: one table per enum that both toString() and its parse function read, so a
// name is written once.
#pragma once

#include <cstddef>
#include <string_view>

namespace handscan {

template <typename E>
struct EnumName {
  E value;
  const char* name;
};

// The name of `e` in `names`; `unknown` for a value the table lacks (an integer cast in).
template <typename E, size_t N>
constexpr const char* nameIn(const EnumName<E> (&names)[N], E e, const char* unknown = "?") {
  for (const EnumName<E>& n : names)
    if (n.value == e) return n.name;
  return unknown;
}

// Sets *out to the value `names` gives `name`; false when none is.
template <typename E, size_t N>
bool parseByName(std::string_view name, const EnumName<E> (&names)[N], E* out) {
  for (const EnumName<E>& n : names)
    if (name == n.name) {
      *out = n.value;
      return true;
    }
  return false;
}

}  // namespace handscan
