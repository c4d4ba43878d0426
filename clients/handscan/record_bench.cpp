// `handscan bench record`: simulated frames → the session store → disk at a trigger rate, through
// a real Session (sim cameras, trigger scheduler, assembler, store; `--feed session`, the
// default) or straight into SessionStore::submit (`--feed store`, bench/paced_feed.h), and in the
// same invocation the storage roots' own sequential write bandwidth with blocks of one record's
// size (store/disk_bandwidth.h). Prints the store's
// sustained rate, its ratio to the disk's, sets recorded and dropped, the store's CPU per frame,
// for lz4 the compression rate per core, whether disk or CPU limits, and a projection to a
// larger host from the per-core and per-disk figures.
#include "clients/handscan/record_bench.h"

#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>

#include "bench/paced_feed.h"
#include "core/calibration.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "drivers/camera/sim/sim_frame_source.h"
#include "store/disk_bandwidth.h"
#include "store/writer.h"

namespace handscan::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr double kMiB = 1024.0 * 1024.0;
constexpr double kGiB = 1024.0 * kMiB;
constexpr uint64_t kKeepFree = 1ull << 30;  // never leave a root with less than this free

struct RecordArgs {
  int cameras = 39, width = 1600, height = 1200;
  double rate = 30, seconds = 5;
  std::string codec = "raw";
  std::vector<std::string> roots = {"/tmp"};
  std::string clip;
  int poses = 2;
  std::string feed = "session";
  std::vector<std::string> stages;
  std::vector<double> sweep;
  double budget_mb = 2048, segment_mb = 1024;
  int compress_threads = 0;
  bool buffered = false, keep = false, json = false, no_anchor = false;
  double anchor_min_gib = 2;
  int project_cores = 16, project_disks = 2;
  double nvme_mb_s = 3000;
};

// Bad usage: CLI11 prints the message and main() returns this code.
CLI::ValidationError usage(const std::string& what) {
  return CLI::ValidationError(what, 2);
}

double processCpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec) / 1e6;
}

// The frames the cameras serve: camera c shows source camera c % loaded.
struct Frames {
  std::shared_ptr<const SimFrameSource> source;
  std::vector<std::string> names;  // one per camera
  size_t loaded = 0;
  std::string kind;  // clip | synthetic

  uint64_t frameBytes() const {
    return static_cast<uint64_t>(source->width()) * static_cast<uint64_t>(source->height()) *
           static_cast<uint64_t>(bytesPerPixel(source->format()));
  }
  uint64_t setBytes() const { return frameBytes() * names.size(); }
};

std::string twoDigits(size_t i) {
  return (i < 10 ? "0" : "") + std::to_string(i);
}

Frames loadFrames(const RecordArgs& a, bool size_given) {
  Frames f;
  const auto n = static_cast<size_t>(a.cameras);
  if (a.clip.empty()) {
    f.kind = "synthetic";
    f.loaded = n;
    f.source =
        std::make_shared<SimFrameSource>(a.cameras, a.width, a.height, PixelFormat::kBayerRG8);
    for (size_t c = 0; c < n; ++c)
      f.names.push_back("cam_" + twoDigits(c));
    return f;
  }
  f.kind = "clip";
  RigCalibration rig;
  try {
    rig = loadRig(fs::path(a.clip) / "rig.yaml");
  } catch (const std::exception& e) {
    throw usage(std::string("--clip: ") + e.what());
  }
  if (rig.cameras.empty()) throw usage("--clip: " + a.clip + "/rig.yaml: no cameras");
  f.loaded = std::min(n, rig.cameras.size());
  std::vector<std::string> loaded_names;
  for (size_t c = 0; c < f.loaded; ++c)
    loaded_names.push_back(rig.cameras[c].name);
  try {
    f.source = std::make_shared<SimFrameSource>(a.clip, loaded_names, a.poses);
  } catch (const std::exception& e) {
    throw usage(std::string("--clip: ") + e.what());
  }
  // More cameras than the clip has: they repeat its views under their own names.
  for (size_t c = 0; c < n; ++c)
    f.names.push_back(loaded_names[c % f.loaded] +
                      (c >= f.loaded ? "_" + std::to_string(c / f.loaded) : ""));
  if (size_given && (f.source->width() != a.width || f.source->height() != a.height))
    throw usage("--width/--height: " + std::to_string(a.width) + "x" + std::to_string(a.height) +
                " differs from the clip's frames (" + std::to_string(f.source->width()) + "x" +
                std::to_string(f.source->height()) + "); leave them out with --clip");
  return f;
}

void validate(const RecordArgs& a, store::Codec* codec) {
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  if (!positive(a.rate)) throw usage("--rate: expected > 0 Hz (got " + json(a.rate).dump() + ")");
  for (double r : a.sweep)
    if (!positive(r)) throw usage("--sweep: expected rates > 0 Hz (got " + json(r).dump() + ")");
  if (!positive(a.seconds) || a.seconds > 3600)
    throw usage("--seconds: expected 0 < S <= 3600 (got " + json(a.seconds).dump() + ")");
  if (a.cameras < 1 || a.cameras > 64)
    throw usage("--cameras: expected 1..64 (got " + std::to_string(a.cameras) + ")");
  if (a.width <= 0 || a.width % 2 || a.width > 16384)
    throw usage("--width: expected an even number of pixels, 2..16384 (got " +
                std::to_string(a.width) + ")");
  if (a.height <= 0 || a.height % 2 || a.height > 16384)
    throw usage("--height: expected an even number of pixels, 2..16384 (got " +
                std::to_string(a.height) + ")");
  if (!store::parseCodec(a.codec, codec))
    throw usage("--codec: expected raw or lz4 (got '" + a.codec + "')");
  if (a.poses < 1) throw usage("--poses: expected >= 1 (got " + std::to_string(a.poses) + ")");
  if (!positive(a.budget_mb)) throw usage("--budget-mb: expected > 0");
  if (!positive(a.segment_mb)) throw usage("--segment-mb: expected > 0");
  if (a.compress_threads < 0) throw usage("--compress-threads: expected >= 0 (0: one per core)");
  if (a.roots.empty()) throw usage("--root: at least one storage root");
  for (const auto& r : a.roots) {
    std::error_code ec;
    if (!fs::is_directory(r, ec)) throw usage("--root: '" + r + "' is not a folder");
    if (::access(r.c_str(), W_OK | X_OK) != 0) throw usage("--root: '" + r + "' is not writable");
  }
  if (a.feed != "session" && a.feed != "store")
    throw usage("--feed: expected session or store (got '" + a.feed + "')");
  if (!positive(a.nvme_mb_s) || a.project_cores < 1 || a.project_disks < 1)
    throw usage("--project-cores, --project-disks, --nvme-mb-s: expected > 0");
}

// Cameras of each root (camera c writes to root c % roots).
std::vector<size_t> camerasPerRoot(size_t cameras, size_t roots) {
  std::vector<size_t> n(roots, 0);
  for (size_t c = 0; c < cameras; ++c)
    ++n[c % roots];
  return n;
}

// Refuses a run that could fill a root: everything offered, as if the disk kept up.
void checkSpace(const RecordArgs& a, const Frames& f, double max_rate) {
  const auto per_root = camerasPerRoot(f.names.size(), a.roots.size());
  const double record = static_cast<double>(store::recordBytes(f.frameBytes()));
  for (size_t i = 0; i < a.roots.size(); ++i) {
    const double upper = max_rate * a.seconds * record * static_cast<double>(per_root[i]);
    const uint64_t avail = store::availableBytes(a.roots[i]);
    if (upper + static_cast<double>(kKeepFree) > static_cast<double>(avail))
      throw usage("--seconds: a run could write up to " + std::to_string(upper / kGiB) +
                  " GiB to " + a.roots[i] + ", which has " +
                  std::to_string(static_cast<double>(avail) / kGiB) +
                  " GiB free (1 GiB is kept free): shorten it or lower --rate");
  }
}

struct Run {
  double rate_hz = 0;
  bench::PacedFeedResult feed;  // with --feed session: the same figures, from the session
  uint64_t partial = 0;         // sets the assembler emitted with cameras missing
  double process_cpu_s = 0;
  std::vector<store::RootStats> roots;
  std::string session;  // kept with --keep
};

// Removes what one run wrote, however it ended.
struct RunFolders {
  std::vector<fs::path> remove;
  bool keep = false;
  ~RunFolders() {
    if (keep) return;
    std::error_code ec;
    for (const auto& p : remove)
      fs::remove_all(p, ec);
  }
};

std::string runName(int index) {
  return "handscan-bench-record-" + std::to_string(::getpid()) + "-" + std::to_string(index);
}

// The daemon's path: sim cameras (no link limit) → trigger scheduler → assembler → store, and
// the configured live stages (none by default) beside it.
Run runSession(const RecordArgs& a, const Frames& f, store::Codec codec, double rate, int index) {
  const std::string name = runName(index);
  RunFolders folders;
  folders.keep = a.keep;
  for (size_t i = 0; i < a.roots.size(); ++i) {
    const fs::path sessions = fs::path(a.roots[i]) / "sessions";
    folders.remove.push_back(sessions / name);
    if (!fs::exists(sessions)) folders.remove.push_back(sessions);  // ours: goes after its child
  }
  DaemonConfig cfg;
  cfg.source = "handscan bench record";
  cfg.storage_root = a.roots[0];
  for (size_t i = 1; i < a.roots.size(); ++i)
    cfg.store_roots.emplace_back(a.roots[i]);
  cfg.store_codec = codec;
  cfg.store_segment_mb = static_cast<uint64_t>(a.segment_mb);
  cfg.store_budget_mb = static_cast<uint64_t>(a.budget_mb);
  cfg.store_compress_threads = a.compress_threads;
  cfg.store_direct_io = !a.buffered;
  cfg.sim_link = SimLink::kNone;  // the cameras' links are not what is measured
  cfg.sim_clip = a.clip;
  cfg.sim_poses = a.poses;
  cfg.sim_width = f.source->width();
  cfg.sim_height = f.source->height();
  cfg.stages = a.stages;
  for (size_t c = 0; c < f.names.size(); ++c) {
    CameraEntry e;
    e.config.name = f.names[c];
    e.config.id = "SIM-" + f.names[c];
    e.config.width = f.source->width();
    e.config.height = f.source->height();
    e.config.pixel_format = f.source->format();
    cfg.cameras.push_back(e);
  }
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec;
  spec.name = name;
  spec.frames = static_cast<uint64_t>(std::llround(rate * a.seconds));
  spec.rate_hz = rate;
  spec.raw_frames = true;
  spec.codec = codec;
  const double cpu0 = processCpuSeconds();
  s.start(spec);
  // The first pulse goes out arm_ms after start() returns.
  const int64_t first_ns = monotonicNowNs() + static_cast<int64_t>(cfg.arm_ms) * 1000000;
  s.waitTriggers(static_cast<int64_t>(a.seconds * 1000) + 10000);
  const int64_t fed_ns = monotonicNowNs();
  s.stop();  // the store's finish(): every set has its fate
  const int64_t done_ns = monotonicNowNs();
  Run r;
  r.rate_hz = rate;
  r.process_cpu_s = processCpuSeconds() - cpu0;
  const SessionCounts c = s.counts();
  r.partial = c.partial;
  r.feed.triggers = c.pulses;
  r.feed.stats = s.store()->stats();
  r.feed.taken =
      r.feed.stats.submitted - r.feed.stats.dropped_backlog - r.feed.stats.dropped_failed;
  r.feed.refused = r.feed.stats.dropped_backlog + r.feed.stats.dropped_failed;
  for (const auto& cam : rig->cameras)
    r.feed.underruns += cam->counters().underruns;
  r.feed.feed_seconds = static_cast<double>(fed_ns - first_ns) / 1e9;
  r.feed.total_seconds = static_cast<double>(done_ns - first_ns) / 1e9;
  const LatenessStats l = s.scheduler()->lateness();
  r.feed.lateness_us_p50 = l.p50_us;
  r.feed.lateness_us_p99 = l.p99_us;
  r.feed.lateness_us_max = l.max_us;
  r.roots = r.feed.stats.roots;
  if (!s.error().empty()) r.feed.stats.failure = s.error();
  if (a.keep) r.session = s.dir().string();
  return r;
}

// Straight into SessionStore::submit from a paced loop: the store alone.
Run runStore(const RecordArgs& a, const Frames& f, store::Codec codec, double rate, int index) {
  const std::string name = runName(index);
  const fs::path session = fs::path(a.roots[0]) / name;
  RunFolders folders;
  folders.keep = a.keep;
  std::error_code ec;
  if (!fs::create_directory(session, ec) || ec)
    throw std::runtime_error(session.string() + ": cannot create the session folder" +
                             (ec ? ": " + ec.message() : " (exists)"));
  folders.remove.push_back(session);
  store::StoreOptions o;
  o.session = session;
  for (size_t i = 1; i < a.roots.size(); ++i) {
    o.extra_roots.emplace_back(a.roots[i]);
    const fs::path sessions = fs::path(a.roots[i]) / "sessions";
    folders.remove.push_back(sessions / name);
    if (!fs::exists(sessions)) folders.remove.push_back(sessions);  // ours: goes after its child
  }
  o.cameras = f.names;
  o.codec = codec;
  o.segment_bytes = static_cast<uint64_t>(a.segment_mb * kMiB);
  o.budget_bytes = static_cast<uint64_t>(a.budget_mb * kMiB);
  o.compress_threads = a.compress_threads;
  o.direct_io = !a.buffered;

  bench::PacedFeedOptions po;
  po.cameras = f.names.size();
  po.rate_hz = rate;
  po.seconds = a.seconds;
  // Enough view buffers for every set the budget can hold: the store, not the pools, drops.
  po.buffers_per_camera =
      static_cast<size_t>(o.budget_bytes / std::max<uint64_t>(1, f.setBytes())) + 8;

  Run r;
  r.rate_hz = rate;
  {
    store::SessionStore st(o);
    const double cpu0 = processCpuSeconds();
    r.feed = bench::runPacedFeed(st, po, [&](size_t camera, uint64_t seq) {
      const cv::Mat& m = f.source->frame(static_cast<int>(camera % f.loaded), seq);
      return bench::FeedImage{m.data, m.total() * m.elemSize(), m.cols, m.rows, f.source->format()};
    });
    r.process_cpu_s = processCpuSeconds() - cpu0;
    r.roots = r.feed.stats.roots;
  }
  if (a.keep) r.session = session.string();
  return r;
}

double ratio(double a, double b) {
  return b > 0 ? a / b : 0;
}

// What the measured figures say a host can take, in MB/s of raw pixels.
struct Limits {
  double disk_mb_s = 0, cpu_mb_s = 0;
  const char* limited_by() const { return disk_mb_s <= cpu_mb_s ? "disk" : "cpu"; }
  double mb_s() const { return std::min(disk_mb_s, cpu_mb_s); }
};

struct PerCore {
  double write_mb_s = 0;     // raw pixels per second of one writer thread's CPU
  double compress_mb_s = 0;  // raw pixels per second of codec-thread CPU (lz4)
  double store_mb_s = 0;     // raw pixels per second of all the store's CPU
  double disk_ratio = 1;     // raw pixels per byte on disk (headers and padding included)
};

PerCore perCore(const store::StoreStats& s) {
  PerCore p;
  const auto raw = static_cast<double>(s.raw_bytes) / 1e6;
  p.write_mb_s = ratio(raw, s.write_cpu_s);
  p.compress_mb_s = ratio(raw, s.compress_cpu_s);
  p.store_mb_s = ratio(raw, s.compress_cpu_s + s.write_cpu_s);
  p.disk_ratio = ratio(static_cast<double>(s.raw_bytes), static_cast<double>(s.disk_bytes));
  return p;
}

// One writer thread per root; lz4 compresses on every core (the writers share them).
Limits limits(store::Codec codec, const PerCore& p, double disk_mb_s, int cores, int roots) {
  Limits l;
  l.disk_mb_s = disk_mb_s * p.disk_ratio;
  const double writers = p.write_mb_s * std::min(cores, roots);
  l.cpu_mb_s = codec == store::Codec::kLz4 ? std::min(p.store_mb_s * cores, writers) : writers;
  return l;
}

json runJson(const RecordArgs& a, const Frames& f, const Run& r) {
  const store::StoreStats& s = r.feed.stats;
  const double frames = static_cast<double>(s.frames_written);
  auto perFrameUs = [&](double seconds) { return frames > 0 ? seconds * 1e6 / frames : 0; };
  const double t = r.feed.total_seconds;
  const bool loss_free =
      s.dropped() == 0 && r.feed.underruns == 0 && r.partial == 0 && s.recorded == r.feed.triggers;
  json roots = json::array();
  for (const auto& root : r.roots)
    roots.push_back({{"path", root.path.string()},
                     {"direct_io", root.direct_io},
                     {"bytes_written", root.bytes_written},
                     {"free_bytes", root.free_bytes},
                     {"failure", root.failure}});
  json j = {
      {"rate_hz", r.rate_hz},
      {"seconds", a.seconds},
      {"triggers", r.feed.triggers},
      {"sets",
       {{"submitted", s.submitted},
        {"recorded", s.recorded},
        {"dropped", s.dropped()},
        {"dropped_by_cause",
         {{store::kDropBacklog, s.dropped_backlog},
          {store::kDropFailed, s.dropped_failed},
          {store::kDropWrite, s.dropped_write}}}}},
      {"partial_sets", r.partial},
      {"loss_free", loss_free},
      {"pool_underruns", r.feed.underruns},
      {"frames_written", s.frames_written},
      {"bytes", {{"raw", s.raw_bytes}, {"payload", s.payload_bytes}, {"disk", s.disk_bytes}}},
      {"offered_mb_s", static_cast<double>(f.setBytes()) * r.rate_hz / 1e6},
      {"sustained_mb_s", ratio(static_cast<double>(s.disk_bytes) / 1e6, t)},
      {"sustained_raw_mb_s", ratio(static_cast<double>(s.raw_bytes) / 1e6, t)},
      {"recorded_sets_per_s", ratio(static_cast<double>(s.recorded), t)},
      {"codec_ratio",
       ratio(static_cast<double>(s.raw_bytes), static_cast<double>(s.payload_bytes))},
      {"disk_ratio", ratio(static_cast<double>(s.raw_bytes), static_cast<double>(s.disk_bytes))},
      {"feed_seconds", r.feed.feed_seconds},
      {"total_seconds", t},
      {"held_peak_mb", static_cast<double>(s.held_peak_bytes) / kMiB},
      {"queued_peak_sets", s.queued_peak_sets},
      {"budget_mb", a.budget_mb},
      {"store_cpu_us_per_frame",
       {{"compress", perFrameUs(s.compress_cpu_s)},
        {"write", perFrameUs(s.write_cpu_s)},
        {"total", perFrameUs(s.compress_cpu_s + s.write_cpu_s)}}},
      {"trigger_lateness_us",
       {{"p50", r.feed.lateness_us_p50},
        {"p99", r.feed.lateness_us_p99},
        {"max", r.feed.lateness_us_max}}},
      {"process_cpu_us_per_frame", perFrameUs(r.process_cpu_s)},
      {"roots", roots},
      {"failure", s.failure},
  };
  if (a.feed == "store")
    j["submit_us"] = {{"p50", r.feed.submit_us_p50},
                      {"p99", r.feed.submit_us_p99},
                      {"max", r.feed.submit_us_max}};
  if (!r.session.empty()) j["session"] = r.session;
  return j;
}

json analysisJson(const RecordArgs& a, const Frames& f, store::Codec codec, const Run& r,
                  double disk_mb_s) {
  const PerCore p = perCore(r.feed.stats);
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int roots = static_cast<int>(a.roots.size());
  const double set_mb = static_cast<double>(f.setBytes()) / 1e6;
  const Limits here = limits(codec, p, disk_mb_s, cores, roots);
  const Limits there =
      limits(codec, p, a.nvme_mb_s * a.project_disks, a.project_cores, a.project_disks);
  json per_core = {{"write_mb_s_per_thread", p.write_mb_s}};
  if (codec == store::Codec::kLz4) {
    per_core["compress_mb_s_per_core"] = p.compress_mb_s;
    per_core["store_mb_s_per_core"] = p.store_mb_s;
  }
  return {
      {"from_rate_hz", r.rate_hz},
      {"per_core", per_core},
      {"this_host",
       {{"cores", cores},
        {"roots", roots},
        {"disk_limit_raw_mb_s", here.disk_mb_s},
        {"cpu_limit_raw_mb_s", here.cpu_mb_s},
        {"limited_by", here.limited_by()},
        {"predicted_loss_free_hz", ratio(here.mb_s(), set_mb)}}},
      {"projection",
       {{"cores", a.project_cores},
        {"nvme_drives", a.project_disks},
        {"nvme_mb_s_each_assumed", a.nvme_mb_s},
        {"disk_limit_raw_mb_s", there.disk_mb_s},
        {"cpu_limit_raw_mb_s", there.cpu_mb_s},
        {"limited_by", there.limited_by()},
        {"loss_free_hz", ratio(there.mb_s(), set_mb)},
        {"assumes",
         "one storage root per drive (one writer thread each), this host's per-core figures, "
         "every core free for the store (capture and live processing need some: an upper "
         "bound)"}}},
  };
}

// The roots' own bandwidth: as many bytes as the largest run wrote there (at least
// --anchor-min-gib in all), blocks of the mean record size, all roots at once.
json anchorJson(const RecordArgs& a, const Frames& f, const std::vector<Run>& runs, double* mb_s) {
  *mb_s = 0;
  const Run& biggest = *std::max_element(runs.begin(), runs.end(), [](const Run& x, const Run& y) {
    return x.feed.stats.disk_bytes < y.feed.stats.disk_bytes;
  });
  const store::StoreStats& s = biggest.feed.stats;
  const uint64_t block =
      s.frames_written ? s.disk_bytes / s.frames_written : store::recordBytes(f.frameBytes());
  const cv::Mat& frame = f.source->frame(0, 0);
  std::vector<uint8_t> pattern(frame.data, frame.data + frame.total() * frame.elemSize());
  std::vector<store::DiskBandwidthOptions> opts;
  std::string capped;
  for (size_t i = 0; i < a.roots.size(); ++i) {
    store::DiskBandwidthOptions o;
    o.dir = a.roots[i];
    o.block_bytes = block;
    o.direct_io = !a.buffered;
    o.pattern = pattern;
    const uint64_t wrote = i < s.roots.size() ? s.roots[i].bytes_written : 0;
    const auto floor =
        static_cast<uint64_t>(a.anchor_min_gib * kGiB / static_cast<double>(a.roots.size()));
    o.bytes = std::max(wrote, floor);
    const uint64_t avail = store::availableBytes(o.dir);
    const uint64_t room = avail > kKeepFree ? avail - kKeepFree : 0;
    if (o.bytes > room) {
      o.bytes = room;
      capped = "capped by free space";
    }
    if (o.bytes < (64u << 20))
      throw std::runtime_error(o.dir.string() + ": too little free space for the disk anchor");
    opts.push_back(o);
  }
  const auto res = store::measureDiskBandwidth(opts);
  *mb_s = store::aggregateMbPerSecond(res);
  json roots = json::array();
  for (const auto& r : res)
    roots.push_back({{"path", r.dir.string()},
                     {"direct_io", r.direct_io},
                     {"fallback", r.fallback},
                     {"bytes", r.bytes},
                     {"block_bytes", r.block_bytes},
                     {"seconds", r.seconds},
                     {"mb_s", r.mbPerSecond()}});
  return {
      {"mb_s", *mb_s},
      {"method", res[0].direct_io ? "O_DIRECT, then fdatasync" : "buffered writes, then fdatasync"},
      {"order", "after the store runs"},
      {"note", capped},
      {"roots", roots}};
}

void printRun(const json& j) {
  std::printf("  %.1f Hz: %s of %s sets recorded, %s dropped (backlog %s, failed %s, write %s)%s\n",
              j["rate_hz"].get<double>(), j["sets"]["recorded"].dump().c_str(),
              j["triggers"].dump().c_str(), j["sets"]["dropped"].dump().c_str(),
              j["sets"]["dropped_by_cause"][store::kDropBacklog].dump().c_str(),
              j["sets"]["dropped_by_cause"][store::kDropFailed].dump().c_str(),
              j["sets"]["dropped_by_cause"][store::kDropWrite].dump().c_str(),
              j["loss_free"].get<bool>() ? "  (loss-free)" : "");
  std::printf(
      "    offered %.0f MB/s; sustained %.0f MB/s to disk (%.0f MB/s of pixels) over %.1f s",
      j["offered_mb_s"].get<double>(), j["sustained_mb_s"].get<double>(),
      j["sustained_raw_mb_s"].get<double>(), j["total_seconds"].get<double>());
  if (j.contains("store_to_disk"))
    std::printf(" = %.0f %% of the disk's", 100 * j["store_to_disk"].get<double>());
  std::printf(
      "\n    codec ratio %.2f (%.2f with headers and padding); held peak %.0f MB of %.0f, "
      "queue peak %s sets\n",
      j["codec_ratio"].get<double>(), j["disk_ratio"].get<double>(),
      j["held_peak_mb"].get<double>(), j["budget_mb"].get<double>(),
      j["queued_peak_sets"].dump().c_str());
  const auto& c = j["store_cpu_us_per_frame"];
  std::string submit;
  if (j.contains("submit_us"))
    submit = "; submit p50 " + std::to_string(std::lround(j["submit_us"]["p50"].get<double>())) +
             " us, max " + std::to_string(std::lround(j["submit_us"]["max"].get<double>())) + " us";
  std::printf(
      "    store CPU per frame %.0f us (compress %.0f, write %.0f); process %.0f us%s; "
      "partial sets %s, pool underruns %s\n",
      c["total"].get<double>(), c["compress"].get<double>(), c["write"].get<double>(),
      j["process_cpu_us_per_frame"].get<double>(), submit.c_str(), j["partial_sets"].dump().c_str(),
      j["pool_underruns"].dump().c_str());
  if (!j["failure"].get<std::string>().empty())
    std::printf("    failure: %s\n", j["failure"].get<std::string>().c_str());
}

void printAnalysis(const json& an, const json& disk, store::Codec codec) {
  if (!disk.is_null())
    std::printf("disk anchor: %.0f MB/s (%s, %s-byte blocks, %.1f GiB)\n",
                disk["mb_s"].get<double>(), disk["method"].get<std::string>().c_str(),
                disk["roots"][0]["block_bytes"].dump().c_str(),
                disk["roots"][0]["bytes"].get<double>() / kGiB);
  const auto& p = an["per_core"];
  std::printf("per core: writer %.0f MB/s of pixels per CPU-second",
              p["write_mb_s_per_thread"].get<double>());
  if (codec == store::Codec::kLz4)
    std::printf(", lz4 %.0f MB/s per core (%.0f MB/s with the writer's share)",
                p["compress_mb_s_per_core"].get<double>(), p["store_mb_s_per_core"].get<double>());
  std::printf("\n");
  const auto& h = an["this_host"];
  if (!disk.is_null())
    std::printf(
        "this host (%s cores, %s roots): disk takes %.0f MB/s of pixels, CPU %.0f: "
        "%s-limited, loss-free up to ~%.1f Hz\n",
        h["cores"].dump().c_str(), h["roots"].dump().c_str(),
        h["disk_limit_raw_mb_s"].get<double>(), h["cpu_limit_raw_mb_s"].get<double>(),
        h["limited_by"].get<std::string>().c_str(), h["predicted_loss_free_hz"].get<double>());
  const auto& x = an["projection"];
  std::printf(
      "projection, %s cores and %s NVMe at %.0f MB/s each (assumed): disk %.0f MB/s of "
      "pixels, CPU %.0f: %s-limited, ~%.1f Hz\n",
      x["cores"].dump().c_str(), x["nvme_drives"].dump().c_str(),
      x["nvme_mb_s_each_assumed"].get<double>(), x["disk_limit_raw_mb_s"].get<double>(),
      x["cpu_limit_raw_mb_s"].get<double>(), x["limited_by"].get<std::string>().c_str(),
      x["loss_free_hz"].get<double>());
}

void run(const RecordArgs& a, bool size_given) {
  store::Codec codec;
  validate(a, &codec);
  const Frames f = loadFrames(a, size_given);
  const std::vector<double> rates = a.sweep.empty() ? std::vector<double>{a.rate} : a.sweep;
  if (a.feed == "session" && f.names.size() > f.loaded)
    throw usage("--cameras: the clip has " + std::to_string(f.loaded) +
                " cameras; a session records each once (--feed store repeats them)");
  checkSpace(a, f, *std::max_element(rates.begin(), rates.end()));
  if (f.kind == "synthetic" && codec == store::Codec::kLz4)
    spdlog::warn("synthetic frames compress unlike the simulator's: give --clip for the lz4 ratio");

  json head = {{"cameras", f.names.size()},
               {"width", f.source->width()},
               {"height", f.source->height()},
               {"pixel_format", toString(f.source->format())},
               {"codec", a.codec},
               {"frames", f.kind},
               {"feed", a.feed == "session"
                            ? "Session: sim cameras -> trigger scheduler -> assembler -> store"
                            : "paced FrameSets of zero-copy views -> SessionStore::submit"},
               {"stages", a.stages},
               {"roots", a.roots},
               {"set_mb", static_cast<double>(f.setBytes()) / 1e6}};
  if (f.kind == "clip") head["clip"] = {{"path", a.clip}, {"poses", f.source->poses()}};
  if (!a.json)
    std::printf("record %zu cameras %dx%d %s, codec %s, %s frames, to %s%s\n", f.names.size(),
                f.source->width(), f.source->height(), toString(f.source->format()),
                a.codec.c_str(), f.kind.c_str(), a.roots[0].c_str(),
                a.roots.size() > 1 ? " (+ more roots)" : "");

  std::vector<Run> runs;
  for (size_t i = 0; i < rates.size(); ++i) {
    const int index = static_cast<int>(i);
    runs.push_back(a.feed == "session" ? runSession(a, f, codec, rates[i], index)
                                       : runStore(a, f, codec, rates[i], index));
    if (!a.json) printRun(runJson(a, f, runs.back()));
  }
  double disk_mb_s = 0;
  json disk;
  if (!a.no_anchor) disk = anchorJson(a, f, runs, &disk_mb_s);

  json out_runs = json::array();
  double best = 0;
  for (const Run& r : runs) {
    json j = runJson(a, f, r);
    if (disk_mb_s > 0) j["store_to_disk"] = j["sustained_mb_s"].get<double>() / disk_mb_s;
    if (j["loss_free"].get<bool>()) best = std::max(best, r.rate_hz);
    out_runs.push_back(j);
  }
  // The most loaded run tells the most about the limits.
  const Run& top = *std::max_element(
      runs.begin(), runs.end(), [](const Run& x, const Run& y) { return x.rate_hz < y.rate_hz; });
  const json an = analysisJson(a, f, codec, top, disk_mb_s);

  if (a.json) {
    json out = head;
    if (a.sweep.empty()) {
      out["run"] = out_runs[0];
    } else {
      out["runs"] = out_runs;
      out["highest_loss_free_hz"] = best;
    }
    out["disk"] = disk;
    out["analysis"] = an;
    std::printf("%s\n", out.dump(2).c_str());
    return;
  }
  if (disk_mb_s > 0)
    for (const auto& j : out_runs)
      std::printf("  %.1f Hz: store / disk = %.2f\n", j["rate_hz"].get<double>(),
                  j["store_to_disk"].get<double>());
  printAnalysis(an, disk, codec);
  if (!a.sweep.empty()) std::printf("highest loss-free rate: %.1f Hz\n", best);
}

}  // namespace

void addRecordBench(CLI::App* bench) {
  auto a = std::make_shared<RecordArgs>();
  CLI::App* rec = bench->add_subcommand(
      "record", "Session store on simulated frames at a trigger rate, beside the disk's bandwidth");
  rec->add_option("--cameras", a->cameras, "Simulated cameras (1..64)")->capture_default_str();
  rec->add_option("--width", a->width, "Frame width (px, even; synthetic frames)")
      ->capture_default_str();
  rec->add_option("--height", a->height, "Frame height (px, even; synthetic frames)")
      ->capture_default_str();
  rec->add_option("--rate", a->rate, "Trigger rate (Hz)")->capture_default_str();
  rec->add_option("--seconds", a->seconds, "Duration of each run (s)")->capture_default_str();
  rec->add_option("--codec", a->codec, "Store codec: raw or lz4")->capture_default_str();
  rec->add_option("--root", a->roots,
                  "Storage root (repeat for several; the first holds the session folder)")
      ->capture_default_str();
  rec->add_option("--clip", a->clip,
                  "Serve this clip's frames (the simulator's noisy frames: what the lz4 ratio "
                  "should be measured on); default: synthetic frames");
  rec->add_option("--feed", a->feed,
                  "session: a real Session (sim cameras, assembler, store); store: paced "
                  "FrameSets straight into SessionStore::submit")
      ->capture_default_str();
  rec->add_option("--stages", a->stages,
                  "Live stages beside the store (--feed session): frame-stats, markers, oneshot")
      ->delimiter(',');
  rec->add_option("--poses", a->poses, "Poses of the clip to cycle through")->capture_default_str();
  rec->add_option("--sweep", a->sweep, "Run at each of these rates; report the highest loss-free")
      ->delimiter(',');
  rec->add_option("--budget-mb", a->budget_mb, "Store memory budget (MiB)")->capture_default_str();
  rec->add_option("--segment-mb", a->segment_mb, "Segment size (MiB)")->capture_default_str();
  rec->add_option("--compress-threads", a->compress_threads, "lz4 threads (0: one per core)")
      ->capture_default_str();
  rec->add_flag("--buffered", a->buffered, "No O_DIRECT (store and anchor)");
  rec->add_flag("--keep", a->keep, "Keep the recorded sessions (default: deleted)");
  rec->add_flag("--no-anchor", a->no_anchor, "Skip the disk's own bandwidth");
  rec->add_option("--anchor-min-gib", a->anchor_min_gib, "Least the disk anchor writes (GiB)")
      ->capture_default_str();
  rec->add_option("--project-cores", a->project_cores, "Projection: cores")->capture_default_str();
  rec->add_option("--project-disks", a->project_disks, "Projection: NVMe drives (one root each)")
      ->capture_default_str();
  rec->add_option("--nvme-mb-s", a->nvme_mb_s, "Projection: assumed write MB/s of one NVMe drive")
      ->capture_default_str();
  rec->add_flag("--json", a->json, "One JSON document on stdout, nothing else (logs on stderr)");
  rec->callback([a, rec] { run(*a, rec->count("--width") > 0 || rec->count("--height") > 0); });
}

}  // namespace handscan::cli
