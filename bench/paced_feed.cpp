#include "bench/paced_feed.h"

#include <time.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace handscan::bench {
namespace {

double threadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_nsec) / 1e9;
}

void sleepUntil(int64_t ns) {
  timespec t{};
  t.tv_sec = ns / 1000000000;
  t.tv_nsec = ns % 1000000000;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, nullptr) != 0) {
  }
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

}  // namespace

PacedFeedResult runPacedFeed(store::SessionStore& store, const PacedFeedOptions& o,
                             const FeedSource& source) {
  PacedFeedResult r;
  std::vector<std::unique_ptr<BufferPool>> pools;
  for (size_t c = 0; c < o.cameras; ++c)
    pools.push_back(std::make_unique<BufferPool>(std::max<size_t>(2, o.buffers_per_camera), 0));

  const auto triggers = static_cast<uint64_t>(std::llround(o.rate_hz * o.seconds));
  const double period_ns = 1e9 / o.rate_hz;
  std::vector<double> submit_us, lateness_us;
  submit_us.reserve(triggers);
  lateness_us.reserve(triggers);
  const double cpu0 = threadCpuSeconds();
  const int64_t start_ns = monotonicNowNs() + 20'000'000;  // a clean first deadline
  for (uint64_t seq = 0; seq < triggers; ++seq) {
    const int64_t planned = start_ns + static_cast<int64_t>(std::llround(period_ns * seq));
    sleepUntil(planned);
    FrameSet set;
    set.seq = seq;
    set.planned_ns = planned;
    set.trigger_ns = monotonicNowNs();
    set.projector_lit = true;
    set.frames.resize(o.cameras);
    set.missing.assign(o.cameras, false);
    for (size_t c = 0; c < o.cameras; ++c) {
      FrameRef& f = set.frames[c];
      f.camera = static_cast<int>(c);
      f.trigger_seq = seq;
      f.frame_id = seq + 1;
      BufferRef buf = pools[c]->acquire();
      if (!buf) {
        ++r.underruns;
        set.missing[c] = true;
        continue;
      }
      const FeedImage img = source(c, seq);
      PooledBuffer* b = buf.get();
      b->data = const_cast<uint8_t*>(img.data);  // a view: the store only reads pixels
      b->size = img.bytes;
      b->width = img.width;
      b->height = img.height;
      b->format = img.format;
      f.camera_timestamp_ns = set.trigger_ns;
      f.host_timestamp_ns = monotonicNowNs();
      f.buffer = std::move(buf);
    }
    set.emitted_ns = monotonicNowNs();
    lateness_us.push_back(static_cast<double>(set.trigger_ns - planned) / 1e3);
    const int64_t t0 = monotonicNowNs();
    const bool taken = store.submit(set);
    submit_us.push_back(static_cast<double>(monotonicNowNs() - t0) / 1e3);
    ++(taken ? r.taken : r.refused);
    ++r.triggers;
  }
  const int64_t fed_ns = monotonicNowNs();
  r.feed_cpu_s = threadCpuSeconds() - cpu0;
  store.finish();
  const int64_t done_ns = monotonicNowNs();
  r.feed_seconds = static_cast<double>(fed_ns - start_ns) / 1e9;
  r.total_seconds = static_cast<double>(done_ns - start_ns) / 1e9;
  r.submit_us_p50 = percentile(submit_us, 0.5);
  r.submit_us_p99 = percentile(submit_us, 0.99);
  r.submit_us_max = percentile(submit_us, 1.0);
  r.lateness_us_p50 = percentile(lateness_us, 0.5);
  r.lateness_us_p99 = percentile(lateness_us, 0.99);
  r.lateness_us_max = percentile(lateness_us, 1.0);
  r.stats = store.stats();
  return r;
}

}  // namespace handscan::bench
