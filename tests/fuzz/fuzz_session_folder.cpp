// A recorded session's own files as a damaged disk, an old tool or a hand edit leave them: the
// input is split on "\n--8<--\n" into manifest.json, sets.jsonl, store.json and framesets.csv
// (a part that is not there: the file is absent), written beside a small valid store (two
// cameras, lz4, written once at start-up). Then what `handscan session show/export/repair` do:
// store::Recording with every set's images read (problems collected), store::SessionReader,
// store::repairSession, and the repaired session opened again. std::invalid_argument and
// std::runtime_error (StoreError among them) with a message are the documented errors.
#include <cstdlib>
#include <string_view>
#include <vector>

#include "recording/recording.h"
#include "store/reader.h"
#include "store/writer.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

namespace fs = std::filesystem;
using namespace handscan;

constexpr std::string_view kSeparator = "\n--8<--\n";
constexpr const char* kParts[] = {"manifest.json", "sets.jsonl", "store.json", "framesets.csv"};

fs::path session() {
  return fuzz::scratch() / "session";
}

// Five sets of two cameras (a 32×24 Bayer one, a 16×12 RGB one), set 3 without camera 1, two
// records to a segment: frames that the readers decode, in more than one segment file.
void writeStore(const fs::path& dir) {
  fs::create_directories(dir);
  BufferPool bayer(8, 32 * 24), rgb(8, 16 * 12 * 3);
  store::StoreOptions o;
  o.session = dir;
  o.cameras = {"cam_00", "cam_01"};
  o.codec = store::Codec::kLz4;
  o.segment_bytes = 2 * store::recordBytes(32 * 24);
  o.direct_io = false;
  o.sync_interval_ms = 0;
  o.writers_per_root = 1;
  o.compress_threads = 1;
  o.preallocate_bytes = 0;  // nothing for repair to give back: each input starts alike
  store::SessionStore st(o);
  for (uint64_t seq = 0; seq < 5; ++seq) {
    FrameSet s;
    s.seq = seq;
    s.trigger_ns = 1000000000 + static_cast<int64_t>(seq) * 33333333;
    s.frames.resize(2);
    s.missing = {false, seq == 3};
    for (int c = 0; c < 2; ++c) {
      if (s.missing[static_cast<size_t>(c)]) continue;
      BufferRef b = (c == 0 ? bayer : rgb).acquire();
      PooledBuffer* p = b.get();
      p->width = c == 0 ? 32 : 16;
      p->height = c == 0 ? 24 : 12;
      p->format = c == 0 ? PixelFormat::kBayerRG8 : PixelFormat::kRGB8;
      p->size = static_cast<size_t>(p->width) * p->height * (c == 0 ? 1 : 3);
      for (size_t i = 0; i < p->size; ++i)
        p->data[i] = static_cast<uint8_t>(i / 7 + seq * 3 + static_cast<size_t>(c));
      FrameRef& f = s.frames[static_cast<size_t>(c)];
      f.camera = c;
      f.frame_id = seq;
      f.host_timestamp_ns = s.trigger_ns + 2000000;
      f.buffer = std::move(b);
    }
    st.submit(s);
  }
  st.finish();
}

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

void readAll(const fs::path& dir) {
  const store::Recording rec(dir);
  std::vector<std::string> problems;
  for (const auto& set : rec.sets()) {
    const std::vector<cv::Mat> images = rec.images(set, &problems);
    if (images.size() != rec.cameras().size())
      fuzz::finding("Recording::images", "not one image per camera");
  }
  (void)store::incompleteness(rec, rec.sets(), problems.size());
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  writeStore(session());
  // HANDSCAN_FUZZ_SEED=FILE writes the store's own files as an input (the corpus's seed).
  if (const char* seed = std::getenv("HANDSCAN_FUZZ_SEED")) {
    const std::string manifest =
        R"({"name": "fuzz", "state": "finished", "spec": {"rate_hz": 30}, "store": {},)"
        R"( "cameras": [{"name": "cam_00"}, {"name": "cam_01"}]})"
        "\n";
    std::string framesets =
        "seq,outcome,cameras_present,missing,recorded,drop_cause,processed,trigger_ns,"
        "emitted_ns,processed_ns,latency_ms\n";
    for (int k = 0; k < 5; ++k)
      framesets += std::to_string(k) + (k == 3 ? ",partial,1,cam_01" : ",complete,2,") + ",1,,1," +
                   std::to_string(1000000000 + k * 33333333) + ",0,0,0\n";
    fuzz::writeFile(seed, manifest + std::string(kSeparator) + slurp(session() / "sets.jsonl") +
                              std::string(kSeparator) + slurp(session() / "store.json") +
                              std::string(kSeparator) + framesets);
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view in(reinterpret_cast<const char*>(data), size);
  const fs::path dir = session();
  for (const char* name : kParts) {
    std::error_code ec;
    fs::remove(dir / name, ec);
    fs::remove(dir / (std::string(name) + ".tmp"), ec);
  }
  size_t at = 0;
  for (const char* name : kParts) {
    if (at > in.size()) break;
    size_t end = in.find(kSeparator, at);
    if (end == std::string_view::npos) end = in.size();
    fuzz::writeFile(dir / name, in.substr(at, end - at));
    at = end + kSeparator.size();
  }
  fuzz::expectOnly<std::invalid_argument, std::runtime_error>("", [&] { readAll(dir); });
  fuzz::expectOnly<std::runtime_error>("", [&] {
    const store::SessionReader r(dir);
    for (const auto& set : r.sets())
      for (size_t c = 0; c < r.layout().cameras.size(); ++c) {
        store::StoredFrame f;
        try {
          r.read(set, c, &f);
        } catch (const store::StoreError& e) {
          fuzz::checkMessage(e, "");
        }
      }
  });
  fuzz::expectOnly<std::runtime_error>("", [&] { store::repairSession(dir); });
  fuzz::expectOnly<std::invalid_argument, std::runtime_error>("", [&] { readAll(dir); });
  return 0;
}
