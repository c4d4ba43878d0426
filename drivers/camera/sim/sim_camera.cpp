#include "drivers/camera/sim/sim_camera.h"

#include <time.h>

#include <algorithm>
#include <queue>
#include <stdexcept>

#include "core/enum_names.h"

namespace handscan {

constexpr EnumName<SimLink> kSimLinkNames[] = {
    {SimLink::kGigE, "gige"}, {SimLink::k10GigE, "10gige"}, {SimLink::kNone, "none"}};

const char* toString(SimLink l) {
  return nameIn(kSimLinkNames, l);
}

bool parseSimLink(const std::string& name, SimLink* l) {
  return parseByName(name, kSimLinkNames, l);
}

double linkBitsPerSecond(SimLink l) {
  switch (l) {
    case SimLink::kGigE:
      return 1e9;
    case SimLink::k10GigE:
      return 1e10;
    case SimLink::kNone:
      return 0;
  }
  return 0;
}

SimCamera::SimCamera(SimCameraHost* host, int source_camera, std::string serial, SimFaults faults)
    : host_(host),
      source_camera_(source_camera),
      serial_(std::move(serial)),
      faults_(faults),
      rng_(faults.seed) {
  clock_offset_ns_ = static_cast<int64_t>(rng_() % 1000000000ull) * 1000;  // an unrelated epoch
}

void SimCamera::open() {
  if (state_ != CameraState::kClosed) throw std::logic_error("SimCamera::open: not closed");
  state_ = CameraState::kOpen;
}

void SimCamera::configure(const CameraConfig& c) {
  if (state_ != CameraState::kOpen) throw std::logic_error("SimCamera::configure: not open");
  const auto& src = host_->source();
  if (c.width != src.width() || c.height != src.height())
    throw std::invalid_argument("cameras." + c.name + ": size " + std::to_string(c.width) + "x" +
                                std::to_string(c.height) + " differs from the simulated frames (" +
                                std::to_string(src.width()) + "x" + std::to_string(src.height()) +
                                ")");
  if (c.pixel_format != src.format())
    throw std::invalid_argument("cameras." + c.name + ".pixel_format: " + toString(c.pixel_format) +
                                " but the simulated frames are " + toString(src.format()));
  if (c.buffers < 2) throw std::invalid_argument("cameras." + c.name + ".buffers: must be >= 2");
  config_ = c;
  pool_ = std::make_unique<BufferPool>(static_cast<size_t>(c.buffers), 0);
}

void SimCamera::start(FrameSink* sink, int index) {
  if (state_ != CameraState::kOpen || !pool_)
    throw std::logic_error("SimCamera::start: not open and configured");
  sink_ = sink;
  index_ = index;
  triggers_seen_ = 0;
  link_free_ns_ = 0;
  dropped_seqs_.clear();
  state_ = CameraState::kStreaming;
}

void SimCamera::stop() {
  if (state_ == CameraState::kStreaming || state_ == CameraState::kLost)
    state_ = CameraState::kOpen;
  host_->quiesce();  // no delivery to our sink is still under way
}

void SimCamera::close() {
  stop();
  state_ = CameraState::kClosed;
}

void SimCamera::expose(const TriggerPulse& p, int64_t* arrival_ns, bool* deliver) {
  *deliver = false;
  const CameraState s = state_.load();
  if (s != CameraState::kStreaming && s != CameraState::kLost) return;
  const int64_t k = static_cast<int64_t>(triggers_seen_++);
  const bool gone = k >= faults_.lost_from && k < faults_.lost_until;
  if (gone) {
    if (s == CameraState::kStreaming) {
      state_ = CameraState::kLost;
      sink_->onStateChange(index_, CameraState::kLost);
    }
    injected_.triggers_missed_while_lost++;
    return;
  }
  if (s == CameraState::kLost) {
    // Back: a reconnected camera restarts its block ids.
    state_ = CameraState::kStreaming;
    counters_.reconnects++;
    sink_->onStateChange(index_, CameraState::kStreaming);
    next_frame_id_ = 1 + rng_() % 60000;
    reconnected_ = true;
  }
  if (k >= faults_.silent_from && k < faults_.silent_until) return;  // hung: streams, sends nothing
  const double bytes =
      static_cast<double>(config_.width) * config_.height * bytesPerPixel(config_.pixel_format);
  const double bps = linkBitsPerSecond(host_->link());
  const int64_t transfer = bps > 0 ? static_cast<int64_t>(bytes * 8 / bps * 1e9) : 0;
  const int64_t ready =
      p.time_ns + static_cast<int64_t>((config_.exposure_us + host_->readoutUs()) * 1e3);
  const int64_t start = std::max(ready, link_free_ns_);
  link_free_ns_ = start + transfer;
  *arrival_ns = link_free_ns_;
  if (k >= faults_.stall_from && k < faults_.stall_until)
    *arrival_ns += static_cast<int64_t>(faults_.stall_ms * 1e6);
  *deliver = true;
}

void SimCamera::deliver(const TriggerPulse& p) {
  if (state_.load() != CameraState::kStreaming) return;
  const uint64_t id = next_frame_id_;
  next_frame_id_ = next_frame_id_ >= 65535 ? 1 : next_frame_id_ + 1;  // block id 0 is invalid
  std::uniform_real_distribution<double> u(0, 1);
  if (faults_.drop_probability > 0 && u(rng_) < faults_.drop_probability) {
    // Lost on the simulated link, as a GigE frame that misses packets.
    injected_.injected_drops++;
    counters_.incomplete++;
    dropped_seqs_.push_back(p.seq);
    return;
  }
  BufferRef buf = pool_->acquire();
  if (!buf) {
    counters_.underruns++;
    return;
  }
  const cv::Mat& img = host_->source().frame(source_camera_, p.seq, p.projector);
  PooledBuffer* b = buf.get();
  b->data = const_cast<uint8_t*>(img.data);  // zero-copy view; consumers only read pixels
  b->size = img.total() * img.elemSize();
  b->width = img.cols;
  b->height = img.rows;
  b->format = config_.pixel_format;
  FrameRef f;
  f.camera = index_;
  f.frame_id = id;
  f.camera_timestamp_ns = p.time_ns + clock_offset_ns_;
  f.host_timestamp_ns = monotonicNowNs();
  f.status = FrameStatus::kOk;
  if (faults_.corrupt_probability > 0 && u(rng_) < faults_.corrupt_probability) {
    f.status = FrameStatus::kCorrupt;
    injected_.injected_corrupt++;
  }
  f.discontinuity = reconnected_;
  reconnected_ = false;
  f.buffer = std::move(buf);
  counters_.completed++;
  sink_->onFrame(std::move(f));
}

SimCameraHost::SimCameraHost(std::shared_ptr<const SimFrameSource> source, SimLink link,
                             double readout_us)
    : source_(std::move(source)), link_(link), readout_us_(readout_us) {
  thread_ = std::thread([this] { run(); });
}

SimCameraHost::~SimCameraHost() {
  quit_ = true;
  pulses_.enqueue(TriggerPulse{});  // wake the thread
  thread_.join();
}

void SimCameraHost::add(SimCamera* camera) {
  cameras_.push_back(camera);
}

void SimCameraHost::pulse(const TriggerPulse& p) {
  pulses_.try_enqueue(p);
}

void SimCameraHost::run() {
  struct Event {
    int64_t at;
    size_t camera;
    TriggerPulse pulse;
    bool operator>(const Event& o) const { return at > o.at; }
  };
  std::priority_queue<Event, std::vector<Event>, std::greater<Event>> due;
  while (!quit_) {
    // Wait for the next pulse, or until the next frame is due.
    TriggerPulse p;
    bool got;
    if (due.empty()) {
      got = pulses_.wait_dequeue_timed(p, std::chrono::milliseconds(50));
    } else {
      const int64_t wait = due.top().at - monotonicNowNs();
      got = wait > 0 ? pulses_.wait_dequeue_timed(p, std::chrono::nanoseconds(wait))
                     : pulses_.try_dequeue(p);
    }
    if (quit_) break;
    std::lock_guard<std::mutex> lock(delivering_);
    if (got) {
      for (size_t c = 0; c < cameras_.size(); ++c) {
        int64_t at;
        bool deliver;
        cameras_[c]->expose(p, &at, &deliver);
        if (deliver) due.push({at, c, p});
      }
    }
    const int64_t now = monotonicNowNs();
    while (!due.empty() && due.top().at <= now) {
      const Event e = due.top();
      due.pop();
      cameras_[e.camera]->deliver(e.pulse);
    }
  }
}

}  // namespace handscan
