#include "daemon/frame_set_assembler.h"

#include <time.h>

#include <algorithm>
#include <cstdlib>

namespace handscan {
namespace {
constexpr size_t kLogKeep = 4096;  // trigger records kept for matching late frames
constexpr int64_t kPollUs = 1000;
// How long a camera's first frame waits for its second: together they show how late the first
// was delivered (GigE stacks hold frames back behind an incomplete one).
constexpr int64_t kHoldNs = 150'000'000;
int64_t threadCpuNs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}
}  // namespace

FrameSetAssembler::FrameSetAssembler(AssemblerOptions options, Emit emit,
                                     CameraCounters* const* camera_counters)
    : options_(std::move(options)),
      emit_(std::move(emit)),
      states_(new std::atomic<CameraState>[static_cast<size_t>(options_.cameras)]),
      matched_(new std::atomic<uint64_t>[static_cast<size_t>(options_.cameras)]) {
  const auto n = static_cast<size_t>(options_.cameras);
  options_.expected_latency_ns.resize(n, 20'000'000);
  camera_counters_.assign(camera_counters, camera_counters + n);
  tracks_.resize(n);
  for (size_t c = 0; c < n; ++c) {
    rings_.push_back(
        std::make_unique<moodycamel::ReaderWriterQueue<FrameRef>>(options_.ring_capacity));
    states_[c] = CameraState::kStreaming;
    matched_[c] = 0;
    tracks_[c].latency_ns = options_.expected_latency_ns[c];
  }
}

FrameSetAssembler::~FrameSetAssembler() {
  stop();
}

void FrameSetAssembler::start() {
  stop_ = false;
  thread_ = std::thread([this] { run(); });
}

void FrameSetAssembler::stop() {
  if (!thread_.joinable()) return;
  stop_ = true;
  wake_.signal();
  thread_.join();
}

void FrameSetAssembler::onFrame(FrameRef&& f) {
  // A buffer that is not the size its header says cannot be recorded readably: refused here,
  // counted, and its set leaves without it (partial), never recorded at the wrong size.
  if (const PooledBuffer* b = f.buffer.get();
      b && b->size != static_cast<size_t>(b->width) * static_cast<size_t>(b->height) *
                          static_cast<size_t>(bytesPerPixel(b->format))) {
    camera_counters_[static_cast<size_t>(f.camera)]->malformed.fetch_add(1,
                                                                         std::memory_order_relaxed);
    return;
  }
  // Capture edge: never blocks, never allocates; a full ring drops the frame (counted).
  if (!rings_[static_cast<size_t>(f.camera)]->try_enqueue(std::move(f))) {
    camera_counters_[static_cast<size_t>(f.camera)]->dropped.fetch_add(1,
                                                                       std::memory_order_relaxed);
  }
  // No wake-up per frame: the assembler polls the rings every kPollUs, which batches the
  // frames of a set into one pass at a cost of at most kPollUs latency.
}

void FrameSetAssembler::onStateChange(int camera, CameraState state) {
  states_[camera].store(state);
  wake_.signal();
}

void FrameSetAssembler::onTrigger(const TriggerRecord& r) {
  triggers_.try_enqueue(r);
  wake_.signal();
}

void FrameSetAssembler::run() {
  const int64_t cpu0 = threadCpuNs();
  while (!stop_.load(std::memory_order_acquire)) {
    wake_.wait(kPollUs);  // woken early by triggers and state changes
    drain(false);
  }
  drain(true);
  counters_.busy_ns = static_cast<uint64_t>(threadCpuNs() - cpu0);
}

void FrameSetAssembler::drain(bool final) {
  TriggerRecord r;
  while (triggers_.try_dequeue(r)) {
    any_trigger_ = true;
    log_.push_back(r);
    if (log_.size() > kLogKeep) log_.pop_front();
    Pending p;
    p.trigger = r;
    p.set.seq = r.seq;
    p.set.trigger_ns = r.actual_ns;
    p.set.planned_ns = r.planned_ns;
    p.set.projector_lit = r.projector;
    p.set.frames.resize(static_cast<size_t>(options_.cameras));
    p.set.missing.assign(static_cast<size_t>(options_.cameras), true);
    p.awaited.resize(static_cast<size_t>(options_.cameras));
    for (int c = 0; c < options_.cameras; ++c)
      p.awaited[c] = states_[c].load() != CameraState::kLost;
    pending_.push_back(std::move(p));
  }
  for (auto& ring : rings_) {
    FrameRef f;
    while (ring->try_dequeue(f))
      place(std::move(f));
  }
  const int64_t now = monotonicNowNs();
  const int64_t hold = std::min(kHoldNs, options_.set_timeout_ns / 2);
  for (auto& t : tracks_)
    if (t.holding && (final || now - t.held.host_timestamp_ns > hold)) placeHeld(t, INT64_MAX);
  emitReady(now, final);
}

int64_t FrameSetAssembler::triggerTime(uint64_t seq) const {
  if (log_.empty() || seq < log_.front().seq || seq > log_.back().seq) return -1;
  return log_[seq - log_.front().seq].actual_ns;
}

FrameSetAssembler::Pending* FrameSetAssembler::pending(uint64_t seq) {
  if (pending_.empty() || seq < pending_.front().set.seq) return nullptr;
  const uint64_t i = seq - pending_.front().set.seq;
  return i < pending_.size() ? &pending_[i] : nullptr;
}

void FrameSetAssembler::place(FrameRef&& f) {
  if (!any_trigger_ || f.host_timestamp_ns < log_.front().actual_ns) {
    counters_.frames_before_start++;
    return;
  }
  CameraTrack& t = tracks_[static_cast<size_t>(f.camera)];
  if (f.discontinuity) {
    if (t.holding) placeHeld(t, INT64_MAX);
    t.anchored = false;
  }
  if (t.anchored) {
    match(std::move(f), f.host_timestamp_ns);
    return;
  }
  if (!t.holding) {
    // A first frame: wait for the next one, or a little while.
    t.held = std::move(f);
    t.holding = true;
    return;
  }
  // Delivery only ever adds delay, so the smaller host-minus-camera offset of the two frames is
  // the closer to when the first one was really complete.
  placeHeld(t, f.host_timestamp_ns - f.camera_timestamp_ns);
  place(std::move(f));
}

void FrameSetAssembler::placeHeld(CameraTrack& t, int64_t other_offset_ns) {
  t.holding = false;
  FrameRef f = std::move(t.held);
  const int64_t offset = std::min(f.host_timestamp_ns - f.camera_timestamp_ns, other_offset_ns);
  const int64_t complete = f.camera_timestamp_ns + offset;
  if (complete < log_.front().actual_ns) {  // delivered late, but from before the first pulse
    counters_.frames_before_start++;
    return;
  }
  match(std::move(f), complete);
}

void FrameSetAssembler::match(FrameRef&& f, int64_t complete_ns) {
  const auto c = static_cast<size_t>(f.camera);
  CameraTrack& t = tracks_[c];
  // The trigger whose time is nearest `target` (the log is in time order).
  auto nearest = [&](int64_t target) -> int64_t {
    auto it = std::lower_bound(log_.begin(), log_.end(), target,
                               [](const TriggerRecord& a, int64_t v) { return a.actual_ns < v; });
    int64_t best = -1, best_error = INT64_MAX;
    for (auto j : {it, it == log_.begin() ? it : it - 1}) {
      if (j == log_.end()) continue;
      if (j->actual_ns > complete_ns) continue;  // a frame cannot precede its trigger
      const int64_t e = std::llabs(j->actual_ns - target);
      if (e < best_error) best_error = e, best = static_cast<int64_t>(j->seq);
    }
    return best;
  };
  int64_t seq = -1;
  if (t.anchored) {
    // The camera's clock since its previous frame, laid on the trigger log: the nearest
    // trigger after the previous one that the frame cannot precede. Drops, wrapping frame ids,
    // irregular rates and jittery camera clocks (up to half a trigger period) do not matter.
    const int64_t last = triggerTime(t.last_seq);
    if (last >= 0) {
      seq = nearest(last + (f.camera_timestamp_ns - t.last_camera_ns));
      if (seq >= 0 && seq <= static_cast<int64_t>(t.last_seq)) {
        const int64_t next = triggerTime(t.last_seq + 1);
        seq = next >= 0 && next <= complete_ns ? static_cast<int64_t>(t.last_seq + 1) : -1;
      }
    }
  } else if (!f.discontinuity && anchor_latency_ns_ < 0) {
    // The session's first frame: the pulse one expected latency before it was complete — the
    // first pulse, unless the camera lost that frame (a GigE camera's first frame can be). Its
    // latency anchors the first frames of the other cameras (the same pulses triggered them).
    seq = nearest(complete_ns - options_.expected_latency_ns[c]);
    if (seq < 0) seq = static_cast<int64_t>(log_.front().seq);
    anchor_latency_ns_ = complete_ns - triggerTime(static_cast<uint64_t>(seq));
  } else {
    // A camera's first frame: the trigger one latency before the frame was complete — the
    // session's first-frame latency, or after a reconnection the camera's own.
    const int64_t latency =
        f.discontinuity || anchor_latency_ns_ < 0 ? t.latency_ns : anchor_latency_ns_;
    seq = nearest(complete_ns - latency);
  }
  if (seq < 0) {
    counters_.frames_orphan++;
    return;
  }
  if (static_cast<uint64_t>(seq) < next_emit_) {
    counters_.frames_late++;
    camera_counters_[c]->late.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  Pending* p = pending(static_cast<uint64_t>(seq));
  if (!p) {
    counters_.frames_orphan++;
    return;
  }
  if (!p->set.missing[c]) {
    counters_.frames_duplicate++;
    return;
  }
  const int64_t latency = complete_ns - p->trigger.actual_ns;
  t.latency_ns = t.anchored ? (7 * t.latency_ns + latency) / 8 : latency;
  t.anchored = true;
  t.last_camera_ns = f.camera_timestamp_ns;
  t.last_seq = static_cast<uint64_t>(seq);
  f.trigger_seq = static_cast<uint64_t>(seq);
  p->set.frames[c] = std::move(f);
  p->set.missing[c] = false;
  matched_[c]++;
  counters_.frames_matched++;
}

void FrameSetAssembler::emitReady(int64_t now, bool flush) {
  while (!pending_.empty()) {
    Pending& p = pending_.front();
    // Every camera is accounted for when it delivered this set's frame, was lost when the
    // trigger went out, or already delivered a later frame (a camera's frames come in order,
    // so this one is not coming).
    bool all = true, any = false;
    for (size_t c = 0; c < p.awaited.size() && all; ++c) {
      const CameraTrack& t = tracks_[c];
      const bool later = t.anchored && t.last_seq > p.trigger.seq;
      // A held first frame may be this set's, even from a camera that was Lost at the trigger.
      const bool held = t.holding && t.held.host_timestamp_ns >= p.trigger.actual_ns;
      all = (!p.set.missing[c] || !p.awaited[c] || later) && !held;
      any = any || p.awaited[c];
    }
    all = all && any;
    const bool due = now - p.trigger.actual_ns > options_.set_timeout_ns;
    if (!(all || due || flush)) break;
    p.set.emitted_ns = now;
    (p.set.complete() ? counters_.sets_complete : counters_.sets_partial)++;
    emit_(std::move(p.set));
    next_emit_ = p.trigger.seq + 1;
    pending_.pop_front();
  }
}

}  // namespace handscan
