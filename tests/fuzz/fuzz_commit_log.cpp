// The session store's set commit log (sets.jsonl, layout.h): decodeSetLine on each line of the
// input. It throws nothing (a line that is not a whole set line gives nothing and a reason), and
// a line it accepts encodes to the values it was written with.
#include <cstdint>
#include <nlohmann/json.hpp>

#include "store/layout.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

using nlohmann::json;

// What the line said, in the fields decodeSetLine reads, against what its SetLine encodes to: a
// value it cannot hold (a camera past int, a segment past u32, a time past i64) must be refused,
// never read as another.
void sameAsWritten(const std::string& text, const std::string& encoded) {
  const json in = json::parse(text), out = json::parse(encoded);
  auto differ = [&](const char* field) {
    handscan::fuzz::finding("decodeSetLine", std::string(field) + " read otherwise: '" + text +
                                                 "' → '" + encoded + "'");
  };
  if (in["seq"] != out["seq"]) differ("seq");
  if (in.contains("dropped")) {
    if (!out.contains("dropped") || in["dropped"] != out["dropped"]) differ("dropped");
    return;
  }
  if (in["outcome"] != out["outcome"]) differ("outcome");
  if (in["records"] != out["records"]) differ("records");
  // The informational fields read as absent when they are no int64 / no boolean.
  const bool time = in.contains("trigger_ns") && in["trigger_ns"].is_number_integer() &&
                    (!in["trigger_ns"].is_number_unsigned() ||
                     in["trigger_ns"].get<uint64_t>() <= static_cast<uint64_t>(INT64_MAX));
  if (out["trigger_ns"] != (time ? in["trigger_ns"] : json(0))) differ("trigger_ns");
  const bool recovered =
      in.contains("recovered") && in["recovered"].is_boolean() && in["recovered"].get<bool>();
  if (out.value("recovered", false) != recovered) differ("recovered");
}

void line(const std::string& text) {
  using namespace handscan;
  fuzz::expectOnly<>("", [&] {
    std::string why;
    const auto l = store::decodeSetLine(text, &why);
    if (!l) {
      if (why.empty()) fuzz::finding("decodeSetLine", "a refusal without a reason");
      return;
    }
    std::string encoded = store::encodeSetLine(*l);
    encoded.pop_back();  // its newline
    if (!store::decodeSetLine(encoded, &why))
      fuzz::finding("decodeSetLine", "its own encoding refused: " + why + ": " + encoded);
    sameAsWritten(text, encoded);
  });
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string all(reinterpret_cast<const char*>(data), size);
  for (size_t start = 0; start <= all.size();) {
    size_t end = all.find('\n', start);
    if (end == std::string::npos) end = all.size();
    line(all.substr(start, end - start));
    start = end + 1;
  }
  return 0;
}
