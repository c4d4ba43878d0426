#include "daemon/session.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <ctime>

#include "daemon/marker_stage.h"
#include "daemon/oneshot_stage.h"

namespace handscan {
namespace fs = std::filesystem;

const char* toString(SessionState s) {
  switch (s) {
    case SessionState::kIdle:
      return "idle";
    case SessionState::kStarting:
      return "starting";
    case SessionState::kRunning:
      return "running";
    case SessionState::kStopping:
      return "stopping";
    case SessionState::kFinished:
      return "finished";
    case SessionState::kFailed:
      return "failed";
  }
  return "?";
}

Session::Session(const DaemonConfig& config, RigDevices* rig) : config_(config), rig_(rig) {}

Session::~Session() {
  stop();
}

void Session::fail(const std::string& why) {
  error_ = why;
  state_ = SessionState::kFailed;
  spdlog::error("session {}: {}", spec_.name, why);
}

void Session::start(const SessionSpec& spec) {
  if (state_ != SessionState::kIdle) throw SessionError("session: start: already started");
  spec_ = spec;
  state_ = SessionState::kStarting;
  const size_t n = rig_->cameras.size();
  // Devices first: a camera that refuses its settings fails the session before anything runs.
  for (size_t i = 0; i < n; ++i) {
    CameraDevice& cam = *rig_->cameras[i];
    const CameraEntry& e = config_.cameras[i];
    try {
      if (cam.state() == CameraState::kClosed) cam.open();
      cam.configure(e.config);
    } catch (const std::exception& ex) {
      for (auto& c : rig_->cameras)
        if (c->state() != CameraState::kClosed) c->close();
      fail("camera " + e.config.name + ": " + ex.what());
      throw SessionError(error_);
    }
    camera_counters_.push_back(const_cast<CameraCounters*>(&cam.counters()));
  }
  if (spec.record) {
    if (spec.name.empty() || spec.name.find('/') != std::string::npos || spec.name == "." ||
        spec.name == "..") {
      fail("name: '" + spec.name + "' is not a valid session name");
      throw SessionError(error_);
    }
    dir_ = config_.storage_root / "sessions" / spec.name;
    if (fs::exists(dir_)) {
      fail("name: session '" + spec.name + "' already exists at " + dir_.string());
      throw SessionError(error_);
    }
    std::vector<std::string> names;
    for (const auto& e : config_.cameras)
      names.push_back(e.config.name);
    try {
      recorder_ =
          std::make_unique<SessionRecorder>(RecorderOptions{dir_, names, spec.raw_frames, 8});
      if (!config_.calibration.empty() && fs::exists(config_.calibration))
        fs::copy_file(config_.calibration, dir_ / "calibration.yaml");
      // The hand model too, so that `handscan process SESSION` finds what the session used.
      const fs::path hand = handModelPath(config_);
      if (!hand.empty() && fs::exists(hand)) fs::copy_file(hand, dir_ / "hand.yaml");
    } catch (const std::exception& ex) {
      fail(std::string("storage: ") + ex.what());
      throw SessionError(error_);
    }
  }
  AssemblerOptions ao;
  ao.cameras = static_cast<int>(n);
  ao.set_timeout_ns = static_cast<int64_t>(config_.set_timeout_ms) * 1000000;
  ao.ring_capacity = config_.ring_capacity;
  for (const auto& e : config_.cameras) {
    // Exposure + readout + one frame over a 1 Gb/s link: where the first frame is expected.
    const double bytes = static_cast<double>(e.config.width) * e.config.height *
                         bytesPerPixel(e.config.pixel_format);
    const double link = e.driver == "sim" ? linkBitsPerSecond(config_.sim_link) : 1e9;
    ao.expected_latency_ns.push_back(
        static_cast<int64_t>((e.config.exposure_us + config_.sim_readout_us) * 1e3 +
                             (link > 0 ? bytes * 8 / link * 1e9 : 0)));
  }
  std::vector<std::unique_ptr<FrameSetStage>> stages;
  for (const auto& name : config_.stages) {
    if (name == "frame-stats") {
      stages.push_back(std::make_unique<FrameStatsStage>());
    } else if (name == "markers") {
      const fs::path rig = calibrationPath(config_), hand = handModelPath(config_);
      try {
        if (rig.empty()) throw std::runtime_error("no calibration (set calibration: or sim.clip:)");
        if (hand.empty()) throw std::runtime_error("no hand model (set hand_model: or sim.clip:)");
        RigCalibration calibration = loadRig(rig);  // first: its error names the file
        HandModel model = HandModel::load(hand);
        stages.push_back(std::make_unique<MarkerStage>(std::move(calibration), std::move(model)));
      } catch (const std::exception& e) {
        for (auto& c : rig_->cameras)
          if (c->state() != CameraState::kClosed) c->close();
        fail(std::string("pipeline.stages: markers: ") + e.what());
        throw SessionError(error_);
      }
    } else if (name == "oneshot") {
      const fs::path rig = calibrationPath(config_);
      try {
        if (rig.empty()) throw std::runtime_error("no calibration (set calibration: or sim.clip:)");
        stages.push_back(std::make_unique<OneshotStage>(loadRig(rig)));
      } catch (const std::exception& e) {
        for (auto& c : rig_->cameras)
          if (c->state() != CameraState::kClosed) c->close();
        fail(std::string("pipeline.stages: oneshot: ") + e.what());
        throw SessionError(error_);
      }
    }
  }
  graph_ = std::make_unique<ProcessingGraph>(
      std::move(stages), config_.max_in_flight, config_.threads, spec.raw_frames,
      [this](FrameSetResult&& r) { onResult(std::move(r)); });
  assembler_ = std::make_unique<FrameSetAssembler>(
      ao, [this](FrameSet&& s) { graph_->submit(std::move(s)); }, camera_counters_.data());
  scheduler_ = std::make_unique<TriggerScheduler>(rig_->trigger.get(), assembler_.get());
  assembler_->start();
  for (size_t i = 0; i < n; ++i) {
    try {
      rig_->cameras[i]->start(assembler_.get(), static_cast<int>(i));
    } catch (const std::exception& ex) {
      fail("camera " + config_.cameras[i].config.name + ": start: " + ex.what());
      stop();
      throw SessionError(error_);
    }
  }
  started_wall_ = std::chrono::system_clock::now();
  started_ns_ = monotonicNowNs();
  TriggerPlan plan;
  plan.rate_hz = spec.rate_hz;
  plan.count = spec.frames;
  plan.projector = config_.projector;
  plan.projector_every = config_.projector_every;
  plan.realtime = config_.realtime;
  plan.arm_ns = static_cast<int64_t>(config_.arm_ms) * 1000000;
  scheduler_->start(plan);
  state_ = SessionState::kRunning;
  if (recorder_) {
    recorder_->writeManifest(manifest());
    monitor_ = std::thread([this] { monitor(); });
  }
  spdlog::info("session {}: running, {} cameras, {} Hz, trigger {}", spec.name, n, spec.rate_hz,
               rig_->trigger->describe());
}

void Session::monitor() {
  while (!monitor_quit_) {
    for (int i = 0; i < 10 && !monitor_quit_; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (monitor_quit_) break;
    try {
      recorder_->writeManifest(manifest());
    } catch (const std::exception& e) {
      spdlog::warn("session {}: manifest: {}", spec_.name, e.what());
    }
  }
}

bool Session::waitTriggers(int64_t timeout_ms) {
  const int64_t until = monotonicNowNs() + timeout_ms * 1000000;
  while (scheduler_ && !scheduler_->finished()) {
    if (monotonicNowNs() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

void Session::trigger() {
  if (state_ == SessionState::kRunning && scheduler_) scheduler_->trigger();
}

void Session::stop() {
  const SessionState s = state_.load();
  if (s != SessionState::kRunning && !(s == SessionState::kFailed && assembler_)) return;
  if (s == SessionState::kRunning) state_ = SessionState::kStopping;
  if (scheduler_) scheduler_->stop();
  // The last frame sets: every pulse has its set once its deadline has passed.
  const uint64_t pulses = scheduler_ ? scheduler_->pulses() : 0;
  const int64_t until =
      monotonicNowNs() + static_cast<int64_t>(config_.set_timeout_ms + 200) * 1000000;
  const auto& a = assembler_->counters();
  while (a.sets_complete + a.sets_partial < pulses && monotonicNowNs() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  assembler_->stop();
  graph_->drain();
  for (auto& cam : rig_->cameras)
    if (cam->state() == CameraState::kStreaming || cam->state() == CameraState::kLost) cam->stop();
  stopped_ns_ = monotonicNowNs();
  monitor_quit_ = true;
  if (monitor_.joinable()) monitor_.join();
  if (state_ == SessionState::kStopping) state_ = SessionState::kFinished;
  bus_.closeAll();
  if (recorder_) {
    recorder_->finish();
    recorder_->writeManifest(manifest());
  }
  spdlog::info("session {}: {}: {} complete, {} partial, {} dropped of {} triggers", spec_.name,
               toString(state_.load()), complete_.load(), partial_.load(), dropped_.load(), pulses);
}

void Session::onResult(FrameSetResult&& r) {
  switch (r.outcome) {
    case SetOutcome::kComplete:
      complete_++;
      break;
    case SetOutcome::kPartial:
      partial_++;
      break;
    case SetOutcome::kDropped:
      dropped_++;
      break;
  }
  {
    std::lock_guard<std::mutex> lock(latency_mutex_);
    latencies_ms_.push_back((r.processed_ns - r.trigger_ns) / 1e6);
  }
  auto ptr = std::make_shared<const FrameSetResult>(std::move(r));
  if (recorder_) recorder_->record(ptr);
  bus_.publish(ptr);
  results_++;
}

SessionCounts Session::counts() const {
  SessionCounts c;
  c.pulses = scheduler_ ? scheduler_->pulses() : 0;
  c.complete = complete_;
  c.partial = partial_;
  c.dropped = dropped_;
  c.results = results_;
  return c;
}

std::vector<double> Session::latenciesMs() const {
  std::lock_guard<std::mutex> lock(latency_mutex_);
  return latencies_ms_;
}

nlohmann::json Session::manifest() const {
  using nlohmann::json;
  json m;
  m["format"] = "handscan-session/1";
  m["name"] = spec_.name;
  m["state"] = toString(state_.load());
  if (!error_.empty()) m["error"] = error_;
  const std::time_t wall = std::chrono::system_clock::to_time_t(started_wall_);
  char buf[64];
  std::strftime(buf, sizeof buf, "%FT%TZ", std::gmtime(&wall));
  m["started_utc"] = buf;
  m["clocks"] = {{"host", "CLOCK_MONOTONIC, ns"}, {"camera", "the camera's timestamp, ns"}};
  m["started_host_ns"] = started_ns_;
  if (const int64_t stopped = stopped_ns_.load()) m["stopped_host_ns"] = stopped;
  m["spec"] = {
      {"frames", spec_.frames}, {"rate_hz", spec_.rate_hz}, {"raw_frames", spec_.raw_frames}};
  m["config"] = config_.source.string();
  m["calibration"] = config_.calibration.empty() ? "" : "calibration.yaml";
  m["trigger"] = {{"line", rig_->trigger ? rig_->trigger->describe() : ""},
                  {"projector", toString(config_.projector)}};
  const SessionCounts c = counts();
  if (scheduler_) {
    const LatenessStats l = scheduler_->lateness();
    m["trigger"]["pulses"] = c.pulses;
    m["trigger"]["realtime"] = scheduler_->realtime();
    m["trigger"]["lateness_us"] = {{"p50", l.p50_us}, {"p99", l.p99_us}, {"max", l.max_us}};
  }
  m["frame_sets"] = {{"complete", c.complete}, {"partial", c.partial}, {"dropped", c.dropped}};
  if (assembler_) {
    const auto& a = assembler_->counters();
    m["frames"] = {{"matched", a.frames_matched.load()},
                   {"late", a.frames_late.load()},
                   {"orphan", a.frames_orphan.load()},
                   {"before_first_pulse", a.frames_before_start.load()},
                   {"duplicate", a.frames_duplicate.load()}};
  }
  json cams = json::array();
  for (size_t i = 0; i < rig_->cameras.size(); ++i) {
    const CameraDevice& cam = *rig_->cameras[i];
    const CameraCounters& k = cam.counters();
    const CameraEntry& e = config_.cameras[i];
    cams.push_back(
        {{"name", e.config.name},
         {"serial", cam.serial()},
         {"driver", e.driver},
         {"role", toString(e.role)},
         {"state", toString(cam.state())},
         {"pulses_sent", c.pulses},
         {"frames_received", assembler_ ? assembler_->framesMatched(static_cast<int>(i)) : 0},
         {"counters",
          {{"completed", k.completed.load()},
           {"missing_packets", k.missing_packets.load()},
           {"resends", k.resends.load()},
           {"timeouts", k.timeouts.load()},
           {"underruns", k.underruns.load()},
           {"late", k.late.load()},
           {"dropped", k.dropped.load()},
           {"reconnects", k.reconnects.load()}}}});
  }
  m["cameras"] = cams;
  m["files"] = {{"triggers", "triggers.csv"},
                {"frame_sets", "framesets.csv"},
                {"frame_stats", "results/frame_stats.csv"},
                {"raw_frames", spec_.raw_frames ? "frames/set_NNNNNN/<camera>.png" : ""}};
  return m;
}

}  // namespace handscan
