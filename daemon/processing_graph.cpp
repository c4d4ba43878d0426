#include "daemon/processing_graph.h"

#include <tbb/parallel_for.h>

namespace handscan {

const char* toString(SetOutcome o) {
  switch (o) {
    case SetOutcome::kComplete: return "complete";
    case SetOutcome::kPartial: return "partial";
    case SetOutcome::kDropped: return "dropped";
  }
  return "?";
}

FrameStats computeFrameStats(const PooledBuffer& img) {
  FrameStats s;
  const int W = img.width * bytesPerPixel(img.format), H = img.height;
  uint64_t sum = 0;
  for (int y = 0; y < H; ++y) {
    const uint8_t* row = img.data + static_cast<size_t>(y) * W;
    uint32_t acc = 0;
    for (int x = 0; x < W; ++x) acc += row[x];
    sum += acc;
  }
  s.mean_level = static_cast<float>(static_cast<double>(sum) / (static_cast<double>(W) * H));
  // Bright blobs on the green sites of even rows (odd columns of RGGB; every pixel otherwise):
  // a run above the threshold starts a blob unless a run of the previous even row overlaps it.
  constexpr uint8_t kThreshold = 128;
  const int step = img.format == PixelFormat::kBayerRG8 ? 2 : 1;
  const int first = img.format == PixelFormat::kBayerRG8 ? 1 : 0;
  std::vector<uint8_t> prev(static_cast<size_t>(W), 0), cur(static_cast<size_t>(W), 0);
  if (img.format == PixelFormat::kRGB8) return s;  // green dots need the mosaic's layout
  for (int y = 0; y < H; y += 2) {
    const uint8_t* row = img.data + static_cast<size_t>(y) * W;
    std::fill(cur.begin(), cur.end(), 0);
    int x = first;
    while (x < W) {
      if (row[x] < kThreshold) {
        x += step;
        continue;
      }
      const int x0 = x;
      bool touches = false;
      while (x < W && row[x] >= kThreshold) {
        cur[x] = 1;
        touches = touches || prev[x] || (x >= step && prev[x - step]) || (x + step < W && prev[x + step]);
        x += step;
      }
      (void)x0;
      if (!touches) ++s.green_dots;
    }
    std::swap(prev, cur);
  }
  return s;
}

void FrameStatsStage::process(const FrameSet& set, FrameSetResult& result) {
  tbb::parallel_for(size_t{0}, set.frames.size(), [&](size_t c) {
    if (set.frames[c].buffer) result.stats[c] = computeFrameStats(*set.frames[c].buffer.get());
  });
}

ProcessingGraph::ProcessingGraph(std::vector<std::unique_ptr<FrameSetStage>> stages,
                                 size_t max_in_flight, size_t concurrency, bool keep_pixels,
                                 Sink sink)
    : stages_(std::move(stages)),
      max_in_flight_(max_in_flight),
      keep_pixels_(keep_pixels),
      sink_(std::move(sink)) {
  using namespace tbb::flow;
  work_ = std::make_unique<function_node<JobPtr, JobPtr>>(graph_, concurrency, [this](JobPtr j) {
    FrameSetResult& r = j->result;
    const size_t n = j->set.frames.size();
    r.stats.assign(n, {});
    r.status.assign(n, FrameStatus::kOk);
    for (size_t c = 0; c < n; ++c)
      if (j->set.frames[c].buffer) r.status[c] = j->set.frames[c].status;
    if (!j->dropped)
      for (auto& stage : stages_) stage->process(j->set, r);
    if (keep_pixels_ && !j->dropped)
      r.set = std::make_shared<const FrameSet>(std::move(j->set));
    j->set = FrameSet();  // buffers go back to their pools now
    return j;
  });
  order_ = std::make_unique<sequencer_node<JobPtr>>(graph_, [](const JobPtr& j) { return j->index; });
  out_ = std::make_unique<function_node<JobPtr>>(graph_, serial, [this](JobPtr j) {
    j->result.processed_ns = monotonicNowNs();
    const bool dropped = j->dropped;
    sink_(std::move(j->result));
    if (!dropped) {
      in_flight_--;
      counters_.processed++;
    }
  });
  make_edge(*work_, *order_);
  make_edge(*order_, *out_);
}

ProcessingGraph::~ProcessingGraph() { drain(); }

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
  r.outcome = set.complete() ? SetOutcome::kComplete : SetOutcome::kPartial;
  counters_.submitted++;
  if (in_flight_.load() >= max_in_flight_) {
    // Full: drop the newest set (this one), keep its place in the order.
    j->dropped = true;
    r.outcome = SetOutcome::kDropped;
    counters_.dropped_full++;
    j->set.frames.resize(set.frames.size());  // statuses only, no pixels
    for (size_t c = 0; c < set.frames.size(); ++c) {
      j->set.frames[c].status = set.frames[c].status;
      if (set.frames[c].buffer) j->set.frames[c].buffer = BufferRef();
    }
    set = FrameSet();
  } else {
    in_flight_++;
    j->set = std::move(set);
  }
  work_->try_put(j);
}

void ProcessingGraph::drain() { graph_.wait_for_all(); }

}  // namespace handscan
