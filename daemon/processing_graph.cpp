#include "daemon/processing_graph.h"

#include <sys/resource.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#ifdef __SSE2__
#include <emmintrin.h>
#endif

#include "core/enum_names.h"

namespace handscan {

constexpr EnumName<SetOutcome> kSetOutcomeNames[] = {{SetOutcome::kComplete, "complete"},
                                                     {SetOutcome::kPartial, "partial"}};

const char* toString(SetOutcome o) {
  return nameIn(kSetOutcomeNames, o);
}

namespace {

// Sum of a row's bytes and, on request, the bitmask of its odd columns >= 128 into `bright`
// (one byte per column, 1 = bright). One pass over memory: the stage is bandwidth-bound.
uint64_t scanRow(const uint8_t* row, int w, uint8_t* bright, bool* any) {
  uint64_t sum = 0;
  int x = 0;
#ifdef __SSE2__
  const __m128i zero = _mm_setzero_si128();
  __m128i acc = zero;
  for (; x + 16 <= w; x += 16) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(row + x));
    acc = _mm_add_epi64(acc, _mm_sad_epu8(v, zero));
    if (bright) {
      const int mask = _mm_movemask_epi8(v) & 0xAAAA;  // odd columns: green sites of RGGB
      if (mask) {
        *any = true;
        for (int b = 1; b < 16; b += 2)
          if (mask & (1 << b)) bright[x + b] = 1;
      }
    }
  }
  sum = static_cast<uint64_t>(_mm_cvtsi128_si64(acc)) +
        static_cast<uint64_t>(_mm_cvtsi128_si64(_mm_unpackhi_epi64(acc, acc)));
#endif
  for (; x < w; ++x) {
    sum += row[x];
    if (bright && (x & 1) && row[x] >= 128) bright[x] = 1, *any = true;
  }
  return sum;
}

}  // namespace

FrameStats computeFrameStats(const PooledBuffer& img) {
  FrameStats s;
  const int W = img.width * bytesPerPixel(img.format), H = img.height;
  const bool dots = img.format == PixelFormat::kBayerRG8;  // green sites need the mosaic
  // Every kRowStep-th row (an even one): the stage proves the plumbing and must cost little
  // of the memory bandwidth the real stages need. Blobs on the green sites of those rows: a run
  // of bright pixels starts a blob unless a run of the previous sampled row overlaps it, so
  // dots at least kRowStep rows tall are counted once.
  constexpr int kRowStep = 4;
  std::vector<uint8_t> prev(static_cast<size_t>(W) + 2, 0), cur(static_cast<size_t>(W) + 2, 0);
  bool prev_any = false;
  uint64_t sum = 0;
  size_t rows = 0;
  for (int y = 0; y < H; y += kRowStep, ++rows) {
    const uint8_t* row = img.data + static_cast<size_t>(y) * W;
    const bool even = dots;
    bool any = false;
    sum += scanRow(row, W, even ? cur.data() + 1 : nullptr, &any);
    if (!even) continue;
    if (any) {
      for (int i = 1; i < W; i += 2) {
        if (!cur[static_cast<size_t>(i) + 1] || (i >= 2 && cur[static_cast<size_t>(i) - 1]))
          continue;
        bool touches = false;
        for (int j = i; j < W && cur[static_cast<size_t>(j) + 1]; j += 2)
          touches = touches || (prev_any && (prev[static_cast<size_t>(j) + 1] ||
                                             prev[static_cast<size_t>(j) - 1] ||
                                             (j + 2 < W && prev[static_cast<size_t>(j) + 3])));
        if (!touches) ++s.green_dots;
      }
    }
    if (prev_any) std::fill(prev.begin(), prev.end(), 0);
    std::swap(prev, cur);
    prev_any = any;
  }
  s.mean_level = static_cast<float>(static_cast<double>(sum) / (static_cast<double>(W) * rows));
  return s;
}

BackgroundWorkers::BackgroundWorkers(int nice) : nice_(nice) {
  observe(true);
}

namespace {
thread_local int t_nice_before = -100;  // -100: this thread's nice was not changed
}

void BackgroundWorkers::on_scheduler_entry(bool is_worker) {
  if (!is_worker) return;
  const id_t tid = static_cast<id_t>(::gettid());
  const int now = ::getpriority(PRIO_PROCESS, tid);
  if (now < nice_ && ::setpriority(PRIO_PROCESS, tid, nice_) == 0) t_nice_before = now;
}

void BackgroundWorkers::on_scheduler_exit(bool is_worker) {
  if (!is_worker || t_nice_before == -100) return;
  ::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), t_nice_before);
  t_nice_before = -100;
}

void FrameStatsStage::process(const FrameSet& set, FrameSetResult& result) {
  tbb::parallel_for(size_t{0}, set.frames.size(), [&](size_t c) {
    if (set.frames[c].buffer) result.stats[c] = computeFrameStats(*set.frames[c].buffer.get());
  });
}

ProcessingGraph::ProcessingGraph(std::vector<std::unique_ptr<FrameSetStage>> stages,
                                 size_t max_in_flight, size_t concurrency, Sink sink)
    : stages_(std::move(stages)), max_in_flight_(max_in_flight), sink_(std::move(sink)) {
  using namespace tbb::flow;
  work_ = std::make_unique<function_node<JobPtr, JobPtr>>(graph_, concurrency, [this](JobPtr j) {
    FrameSetResult& r = j->result;
    const size_t n = j->set.frames.size();
    r.stats.assign(n, {});
    r.status.assign(n, FrameStatus::kOk);
    for (size_t c = 0; c < n; ++c)
      if (j->set.frames[c].buffer) r.status[c] = j->set.frames[c].status;
    if (!j->skipped) {
      r.stage_ms.reserve(stages_.size());
      for (auto& stage : stages_) {
        const int64_t t0 = monotonicNowNs();
        stage->process(j->set, r);
        r.stage_ms.push_back(static_cast<float>((monotonicNowNs() - t0) / 1e6));
      }
    }
    j->set = FrameSet();  // buffers go back to their pools now
    return j;
  });
  order_ =
      std::make_unique<sequencer_node<JobPtr>>(graph_, [](const JobPtr& j) { return j->index; });
  out_ = std::make_unique<function_node<JobPtr>>(graph_, serial, [this](JobPtr j) {
    j->result.processed_ns = monotonicNowNs();
    const bool skipped = j->skipped;
    sink_(std::move(j->result));
    if (!skipped) {
      in_flight_--;
      counters_.processed++;
    }
  });
  make_edge(*work_, *order_);
  make_edge(*order_, *out_);
}

ProcessingGraph::~ProcessingGraph() {
  drain();
}

void ProcessingGraph::submit(FrameSet&& set) {
  auto j = std::make_shared<Job>();
  j->index = next_index_++;
  FrameSetResult& r = j->result;
  r.seq = set.seq;
  r.trigger_ns = set.trigger_ns;
  r.planned_ns = set.planned_ns;
  r.emitted_ns = set.emitted_ns;
  r.projector_lit = set.projector_lit;
  r.missing = set.missing;
  r.arrival_ns.resize(set.frames.size(), 0);
  for (size_t c = 0; c < set.frames.size(); ++c)
    if (set.frames[c].buffer) r.arrival_ns[c] = set.frames[c].host_timestamp_ns;
  r.outcome = set.complete() ? SetOutcome::kComplete : SetOutcome::kPartial;
  counters_.submitted++;
  if (in_flight_.load() >= max_in_flight_) {
    // Full: skip the newest set (this one), keep its place in the order.
    j->skipped = true;
    r.processed = false;
    counters_.skipped_full++;
    set = FrameSet();  // its buffers go back to their pools now
  } else {
    in_flight_++;
    j->set = std::move(set);
  }
  work_->try_put(j);
}

std::vector<std::string> ProcessingGraph::stageNames() const {
  std::vector<std::string> names;
  for (const auto& s : stages_)
    names.push_back(s->name());
  return names;
}

void ProcessingGraph::drain() {
  graph_.wait_for_all();
}

}  // namespace handscan
