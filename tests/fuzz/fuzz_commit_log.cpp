// The session store's set commit log (sets.jsonl, layout.h): decodeSetLine on each line of the
// input. It throws nothing (a line that is not a whole set line gives nothing and a reason), and
// a line it accepts says the same when encoded again and read back.
#include "store/layout.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

bool same(const handscan::store::SetLine& a, const handscan::store::SetLine& b) {
  if (a.seq != b.seq || a.dropped != b.dropped) return false;
  if (!a.dropped.empty()) return true;  // a drop line holds nothing else
  if (a.outcome != b.outcome || a.trigger_ns != b.trigger_ns || a.recovered != b.recovered ||
      a.records.size() != b.records.size())
    return false;
  for (size_t i = 0; i < a.records.size(); ++i)
    if (a.records[i].camera != b.records[i].camera ||
        a.records[i].segment != b.records[i].segment || a.records[i].offset != b.records[i].offset)
      return false;
  return true;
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
    const auto back = store::decodeSetLine(encoded, &why);
    if (!back) fuzz::finding("decodeSetLine", "its own encoding refused: " + why + ": " + encoded);
    if (!same(*l, *back))
      fuzz::finding("decodeSetLine", "reads back otherwise: '" + text + "' → '" + encoded + "'");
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
