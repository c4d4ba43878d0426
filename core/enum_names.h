// Parsing an enum from the name its toString() gives.
#pragma once

#include <initializer_list>
#include <string>

namespace handscan {

// Sets *out to the value of `all` whose toString() is `name`; false when none is.
template <typename E>
bool parseByName(const std::string& name, std::initializer_list<E> all, E* out) {
  for (E e : all)
    if (name == toString(e)) {
      *out = e;
      return true;
    }
  return false;
}

}  // namespace handscan
