#include "daemon/service/preflight.h"

#include <spdlog/spdlog.h>
#include <sys/timex.h>
#include <time.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <thread>

#include "daemon/session.h"
#include "store/disk_bandwidth.h"
#include "store/record.h"

namespace handscan::service {
namespace fs = std::filesystem;

namespace {

v1::CheckItem* item(v1::CheckReport* r, const std::string& name, v1::CheckLevel level,
                    const std::string& detail, double value = 0, double limit = 0,
                    const std::string& unit = "") {
  v1::CheckItem* i = r->add_items();
  i->set_name(name);
  i->set_level(level);
  i->set_detail(detail);
  i->set_value(value);
  i->set_limit(limit);
  i->set_unit(unit);
  return i;
}

v1::CheckLevel levelOf(double share, double warn, double fail) {
  return share > fail   ? v1::CHECK_LEVEL_FAIL
         : share > warn ? v1::CHECK_LEVEL_WARN
                        : v1::CHECK_LEVEL_OK;
}

uint64_t frameBytes(const CameraConfig& c) {
  return static_cast<uint64_t>(c.width) * c.height * bytesPerPixel(c.pixel_format);
}

long readLong(const fs::path& p) {
  std::ifstream f(p);
  long v = -1;
  f >> v;
  return f ? v : -1;
}

}  // namespace

v1::CheckReport runPreflight(const DaemonConfig& config, RigDevices* rig,
                             const PreflightOptions& o) {
  v1::CheckReport r;
  bool gige = false;
  for (const auto& e : config.cameras)
    gige = gige || e.driver == "aravis";

  // Link bandwidth: the busiest camera.
  double worst = 0;
  std::string worst_cam;
  for (const auto& e : config.cameras) {
    const double link = cameraLinkBitsPerSecond(config, e);
    if (link <= 0) continue;
    const double share = frameBytes(e.config) * 8.0 * o.rate_hz / link;
    if (share > worst) {
      worst = share;
      worst_cam = e.config.name;
    }
  }
  if (worst_cam.empty()) {
    item(&r, "link_bandwidth", v1::CHECK_LEVEL_OK, "no camera link to fill (simulated link none)");
  } else {
    item(&r, "link_bandwidth", levelOf(worst, 0.8, 0.95),
         fmt::format("busiest camera {}: {:.0f} % of its link at {} Hz", worst_cam, worst * 100,
                     o.rate_hz),
         worst * 100, 95, "%");
  }

  // MTU and socket buffers matter for GigE Vision streams only.
  long mtu = 0;
  std::string mtu_if;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator("/sys/class/net", ec)) {
    if (e.path().filename() == "lo") continue;
    const long m = readLong(e.path() / "mtu");
    if (m > mtu) {
      mtu = m;
      mtu_if = e.path().filename().string();
    }
  }
  if (!gige)
    item(&r, "mtu", v1::CHECK_LEVEL_OK,
         fmt::format("no GigE Vision camera (largest MTU {} on {})", mtu, mtu_if), mtu, 9000);
  else
    item(&r, "mtu", mtu >= 9000 ? v1::CHECK_LEVEL_OK : v1::CHECK_LEVEL_WARN,
         mtu >= 9000 ? fmt::format("jumbo frames on {} (MTU {})", mtu_if, mtu)
                     : fmt::format("largest MTU {} ({}): without jumbo frames (9000) each frame "
                                   "takes 6x the packets",
                                   mtu, mtu_if),
         mtu, 9000, "bytes");
  const long rmem = readLong("/proc/sys/net/core/rmem_max");
  const long want = 32l << 20;
  if (!gige)
    item(&r, "socket_buffers", v1::CHECK_LEVEL_OK,
         fmt::format("no GigE Vision camera (net.core.rmem_max {})", rmem), rmem, want);
  else
    item(&r, "socket_buffers", rmem >= want ? v1::CHECK_LEVEL_OK : v1::CHECK_LEVEL_WARN,
         fmt::format("net.core.rmem_max {} bytes; GigE streams want {} "
                     "(systemd/sysctl.d/60-handscan.conf)",
                     rmem, want),
         rmem, want, "bytes");

  // Storage, when the session will record frames.
  if (o.record_frames) {
    std::vector<fs::path> roots = {config.storage_root};
    roots.insert(roots.end(), config.store_roots.begin(), config.store_roots.end());
    std::vector<double> per_set(roots.size(), 0);
    for (size_t c = 0; c < config.cameras.size(); ++c)
      per_set[c % roots.size()] += store::recordBytes(frameBytes(config.cameras[c].config));
    for (size_t k = 0; k < roots.size(); ++k) {
      fs::create_directories(roots[k], ec);
      double free = 0;
      try {
        free = static_cast<double>(store::availableBytes(roots[k]));
      } catch (const std::exception& e) {
        item(&r, "storage_space", v1::CHECK_LEVEL_FAIL, e.what());
        continue;
      }
      const double need = per_set[k] * o.rate_hz * o.duration_s;
      item(&r, "storage_space", need > free ? v1::CHECK_LEVEL_FAIL : v1::CHECK_LEVEL_OK,
           fmt::format("{}: {:.1f} GB free, {:.0f} s at {} Hz need {:.1f} GB (raw)",
                       roots[k].string(), free / 1e9, o.duration_s, o.rate_hz, need / 1e9),
           free / 1e9, need / 1e9, "GB");
      store::DiskBandwidthOptions b;
      b.dir = roots[k];
      b.bytes = 256ull << 20;
      b.block_bytes = 4u << 20;
      b.direct_io = config.store_direct_io;
      try {
        const store::DiskBandwidth m = store::measureDiskBandwidth(b);
        const double need_mb = per_set[k] * o.rate_hz / 1e6;
        item(&r, "storage_bandwidth", levelOf(need_mb / std::max(1.0, m.mbPerSecond()), 0.8, 1.0),
             fmt::format("{}: {:.0f} MB/s measured{}, {:.0f} MB/s needed at {} Hz (raw)",
                         roots[k].string(), m.mbPerSecond(), m.direct_io ? " (O_DIRECT)" : "",
                         need_mb, o.rate_hz),
             m.mbPerSecond(), need_mb, "MB/s");
      } catch (const std::exception& e) {
        item(&r, "storage_bandwidth", v1::CHECK_LEVEL_FAIL, e.what());
      }
    }
  }

  // Clock: synchronised system clock (manifests carry wall time), monotonic resolution.
  timex tx{};
  const int clock_state = ::adjtimex(&tx);
  timespec res{};
  clock_getres(CLOCK_MONOTONIC, &res);
  const bool synced = clock_state != TIME_ERROR && !(tx.status & STA_UNSYNC);
  item(&r, "clock", synced ? v1::CHECK_LEVEL_OK : v1::CHECK_LEVEL_WARN,
       fmt::format("system clock {}; CLOCK_MONOTONIC resolution {} ns",
                   synced ? "synchronised" : "not synchronised (NTP/PTP): wall times may drift",
                   res.tv_nsec),
       static_cast<double>(res.tv_nsec), 1000, "ns");

  // The trigger self-test: a short session that keeps nothing.
  Session s(config, rig);
  SessionSpec spec;
  spec.name = "check";
  spec.record = false;
  spec.frames = o.triggers;
  spec.rate_hz = o.rate_hz;
  spec.stages = std::vector<std::string>{};
  auto sub = s.bus().subscribe(o.triggers + 16);
  try {
    s.start(spec);
  } catch (const std::exception& e) {
    item(&r, "trigger", v1::CHECK_LEVEL_FAIL, std::string("self-test did not start: ") + e.what());
    r.set_ok(false);
    return r;
  }
  const int64_t wait_ms = static_cast<int64_t>(o.triggers / o.rate_hz * 1000) + 2000;
  s.waitTriggers(wait_ms);
  s.stop();
  const size_t n = config.cameras.size();
  std::vector<std::vector<double>> latency(n);
  ResultPtr res_ptr;
  while (sub->pop(&res_ptr, std::chrono::milliseconds(0)))
    for (size_t c = 0; c < n && c < res_ptr->arrival_ns.size(); ++c)
      if (res_ptr->arrival_ns[c])
        latency[c].push_back((res_ptr->arrival_ns[c] - res_ptr->trigger_ns) / 1e6);
  const uint64_t sent = s.counts().pulses;
  bool cameras_ok = true;
  for (size_t c = 0; c < n; ++c) {
    v1::CameraCheck* cc = r.add_cameras();
    cc->set_camera(config.cameras[c].config.name);
    cc->set_sent(static_cast<uint32_t>(sent));
    cc->set_answered(static_cast<uint32_t>(latency[c].size()));
    auto& v = latency[c];
    std::sort(v.begin(), v.end());
    if (!v.empty()) {
      cc->set_latency_p50_ms(v[v.size() / 2]);
      cc->set_latency_max_ms(v.back());
    }
    const bool ok = sent > 0 && v.size() == sent;
    cc->set_level(ok ? v1::CHECK_LEVEL_OK : v1::CHECK_LEVEL_FAIL);
    cameras_ok = cameras_ok && ok;
  }
  const LatenessStats l = s.scheduler() ? s.scheduler()->lateness() : LatenessStats{};
  const bool rt = s.scheduler() && s.scheduler()->realtime();
  v1::CheckLevel trig = sent == o.triggers ? v1::CHECK_LEVEL_OK : v1::CHECK_LEVEL_FAIL;
  if (trig == v1::CHECK_LEVEL_OK && !rt) trig = v1::CHECK_LEVEL_WARN;
  item(&r, "trigger", trig,
       fmt::format("{} of {} pulses at {} Hz, lateness p99 {:.0f} µs, max {:.0f} µs{}; {}", sent,
                   o.triggers, o.rate_hz, l.p99_us, l.max_us,
                   rt ? " (SCHED_FIFO)" : " (SCHED_FIFO refused: SCHED_OTHER)",
                   cameras_ok ? "every camera answered every pulse"
                              : "some cameras did not answer (see cameras)"),
       l.p99_us, 1000, "us");
  bool ok = cameras_ok;
  for (const auto& i : r.items())
    ok = ok && i.level() != v1::CHECK_LEVEL_FAIL;
  r.set_ok(ok);
  return r;
}

}  // namespace handscan::service
