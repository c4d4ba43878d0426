// What every fuzz target shares: a scratch folder of its own process, writing the input to a
// file there, and the rule of what may come out of a parser. A parser of outside input answers
// bad bytes with its documented error (a message naming the file and the field); anything else
// (std::bad_alloc from a count it believed, std::length_error, std::out_of_range from .at(), a
// JSON library's type_error, an undocumented exception) is a finding: abort(), so that libFuzzer
// keeps the input and the replay test fails on it.
#pragma once

#include <cxxabi.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <new>
#include <stdexcept>
#include <string>
#include <string_view>
#include <typeinfo>

// libFuzzer's entry points (replay_main.cpp calls the same ones).
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);
extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv);

namespace handscan::fuzz {

// A folder of this process's own under the temporary directory, removed at exit; libFuzzer's
// -fork and -jobs run several processes, each with its own.
inline const std::filesystem::path& scratch() {
  // The exit handler is registered while `dir` is being made, so it runs after `dir` is
  // destroyed: it removes the folder by this copy, which nothing destroys (the folders were
  // left behind before).
  static char copy[4096];
  static const std::filesystem::path dir = [] {
    std::filesystem::path d =
        std::filesystem::temp_directory_path() / ("handscan_fuzz_" + std::to_string(::getpid()));
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    std::snprintf(copy, sizeof copy, "%s", d.c_str());
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(copy, ec);
    });
    return d;
  }();
  return dir;
}

inline void writeFile(const std::filesystem::path& path, std::string_view bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!f) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
}

// The input as the file `name` in scratch(), for a parser that reads a file.
inline std::filesystem::path inputFile(const char* name, const uint8_t* data, size_t size) {
  const std::filesystem::path file = scratch() / name;
  writeFile(file, {reinterpret_cast<const char*>(data), size});
  return file;
}

[[noreturn]] inline void finding(const char* what, const std::string& detail) {
  std::fprintf(stderr, "\nFUZZ FINDING: %s: %s\n", what, detail.c_str());
  std::fflush(stderr);
  std::abort();
}

inline std::string typeName(const std::type_info& t) {
  int status = 0;
  char* n = abi::__cxa_demangle(t.name(), nullptr, nullptr, &status);
  std::string out = status == 0 && n ? n : t.name();
  std::free(n);
  return out;
}

// A documented error must say what is wrong and where: its message names `must_name` (the
// file, usually; empty: only non-empty is asked).
inline void checkMessage(const std::exception& e, const std::string& must_name) {
  const std::string what = e.what();
  if (what.empty()) finding(typeName(typeid(e)).c_str(), "an empty message");
  if (!must_name.empty() && what.find(must_name) == std::string::npos)
    finding(typeName(typeid(e)).c_str(), "the message does not name " + must_name + ": " + what);
}

template <typename... Documented>
struct Expect;
template <>
struct Expect<> {
  template <typename F>
  static void run(F& parse, const std::string&) {
    parse();
  }
};
template <typename E, typename... Rest>
struct Expect<E, Rest...> {
  template <typename F>
  static void run(F& parse, const std::string& must_name) {
    try {
      Expect<Rest...>::run(parse, must_name);
    } catch (const std::bad_alloc&) {
      throw;  // before a documented base could take it: what a believed count asked for
    } catch (const std::length_error&) {
      throw;
    } catch (const E& e) {
      checkMessage(e, must_name);
    }
  }
};

// Runs `parse`; the exception types `Documented...` are the parser's answer to bad input.
// Everything else that comes out of it is a finding.
template <typename... Documented, typename F>
void expectOnly(const std::string& must_name, F&& parse) {
  try {
    Expect<Documented...>::run(parse, must_name);
  } catch (const std::bad_alloc& e) {
    finding("std::bad_alloc", e.what());
  } catch (const std::length_error& e) {
    finding("std::length_error", e.what());
  } catch (const std::exception& e) {
    finding(("undocumented " + typeName(typeid(e))).c_str(), e.what());
  } catch (...) {
    finding("an exception not derived from std::exception", "");
  }
}

}  // namespace handscan::fuzz
