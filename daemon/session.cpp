#include "daemon/session.h"

#include <spdlog/spdlog.h>
#include <sys/statvfs.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <ctime>

#include "core/printable.h"
#include "daemon/marker_stage.h"
#include "daemon/oneshot_stage.h"
#include "daemon/stages.h"

namespace handscan {
namespace fs = std::filesystem;

namespace {
constexpr size_t kStageWindow = 256;  // sets per stage in the latency window
constexpr size_t kRecentOneshot = 4;  // one-shot sets kept for GetMesh
}  // namespace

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

std::string sessionNameProblem(const std::string& name) {
  const std::string rule = "letters, digits and . _ - (1..128, not starting with . _ -) (got '" +
                           printable(name, 64) + "')";
  if (name.empty() || name.size() > 128) return rule;
  if (name[0] == '.' || name[0] == '_' || name[0] == '-') return rule;
  for (const char ch : name)
    if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '.' && ch != '_' && ch != '-')
      return rule;
  return "";
}

Session::Session(const DaemonConfig& config, RigDevices* rig) : config_(config), rig_(rig) {}

CameraCounts Session::cameraCounters(size_t i) const {
  if (i >= camera_counters_.size() || i >= counters_at_start_.size()) return {};
  return since(read(*camera_counters_[i]), counters_at_start_[i]);
}

Session::~Session() {
  stop();
}

void Session::fail(const std::string& why) {
  error_ = why;
  state_ = SessionState::kFailed;
  // The caller reports it (handscand prints it once; an RPC returns it).
  spdlog::debug("session {}: {}", spec_.name, why);
}

void Session::start(const SessionSpec& spec) {
  if (state_ != SessionState::kIdle) throw SessionError("session: start: already started");
  spec_ = spec;
  state_ = SessionState::kStarting;
  const size_t n = rig_->cameras.size();
  // start() is one transaction: when a step fails, what the steps before it set up is undone
  // (the store and the recorder gone, a session folder it created removed: nothing was
  // recorded yet; the cameras closed once it has configured them, except when only the name
  // is refused), the session fails with the reason and start() throws it.
  bool created = false, configured = false;
  auto refuse = [&](const std::string& why, bool keep_cameras = false) {
    recorder_.reset();
    store_.reset();
    std::error_code ec;
    if (created) fs::remove_all(dir_, ec);
    if (configured && !keep_cameras)
      for (auto& c : rig_->cameras)
        if (c->state() != CameraState::kClosed) c->close();
    fail(why);
    throw SessionError(error_);
  };
  if (const std::string why = sessionNameProblem(spec.name); spec.record && !why.empty())
    refuse("name: " + why);
  if (const std::string why = rig_->trigger->unready(); !why.empty()) refuse(why);
  trigger_failed_at_start_ = rig_->trigger->failed();
  // The store holds frames by reference while the disks catch up: the camera pools grow by the
  // sets its budget holds, so a slow disk shows up as store drops, never as capture underruns.
  if (spec.record && spec.raw_frames) {
    uint64_t set_bytes = 0;
    for (const auto& e : config_.cameras)
      set_bytes += static_cast<uint64_t>(e.config.width) * e.config.height *
                   bytesPerPixel(e.config.pixel_format);
    budget_sets_ =
        std::max<uint64_t>(1, (config_.store_budget_mb << 20) / std::max<uint64_t>(1, set_bytes));
  }
  // Devices first: a camera that refuses its settings fails the session before anything runs.
  configured = true;  // from here a failure closes the cameras
  for (size_t i = 0; i < n; ++i) {
    CameraDevice& cam = *rig_->cameras[i];
    const CameraEntry& e = config_.cameras[i];
    try {
      if (cam.state() == CameraState::kClosed) cam.open();
      CameraConfig cc = e.config;
      cc.buffers += static_cast<int>(std::min<uint64_t>(budget_sets_, 4096));
      cam.configure(cc);
    } catch (const std::exception& ex) {
      refuse("camera " + e.config.name + ": " + ex.what());
    }
    camera_counters_.push_back(const_cast<CameraCounters*>(&cam.counters()));
    counters_at_start_.push_back(read(cam.counters()));
  }
  if (spec.record) {
    dir_ = config_.storage_root / "sessions" / spec.name;
    if (fs::exists(dir_))
      refuse("name: session '" + spec.name + "' already exists at " + dir_.string(),
             /*keep_cameras=*/true);
    std::vector<std::string> names;
    for (const auto& e : config_.cameras)
      names.push_back(e.config.name);
    try {
      if (spec.raw_frames) checkStorage();  // before anything is created
      fs::create_directories(dir_);
      created = true;
      if (spec.raw_frames) openStore();
      recorder_ = std::make_unique<SessionRecorder>(RecorderOptions{dir_, names, store_.get()});
      if (!config_.calibration.empty() && fs::exists(config_.calibration))
        fs::copy_file(config_.calibration, dir_ / "calibration.yaml");
      // Provenance: the configuration as it was when the session ran.
      if (!config_.source.empty() && fs::is_regular_file(config_.source))
        fs::copy_file(config_.source, dir_ / "config.yaml");
      // The hand model too, so that `handscan process SESSION` finds what the session used.
      const fs::path hand = handModelPath(config_);
      if (!hand.empty() && fs::exists(hand)) fs::copy_file(hand, dir_ / "hand.yaml");
    } catch (const std::exception& ex) {
      refuse(std::string("storage: ") + ex.what());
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
    const double link = cameraLinkBitsPerSecond(config_, e);
    ao.expected_latency_ns.push_back(
        static_cast<int64_t>((e.config.exposure_us + config_.sim_readout_us) * 1e3 +
                             (link > 0 ? bytes * 8 / link * 1e9 : 0)));
  }
  std::vector<std::unique_ptr<FrameSetStage>> stages;
  for (const auto& name : spec.stages.value_or(config_.stages)) {
    try {
      stages.push_back(makeStage(name, calibrationPath(config_), handModelPath(config_)));
    } catch (const std::exception& e) {
      refuse("pipeline.stages: " + name + ": " + e.what());
    }
  }
  // Recording comes before live processing: the stages' workers yield to the store's writers.
  if (store_) background_ = std::make_unique<BackgroundWorkers>(5);
  graph_ =
      std::make_unique<ProcessingGraph>(std::move(stages), config_.max_in_flight, config_.threads,
                                        [this](FrameSetResult&& r) { onResult(std::move(r)); });
  stage_names_ = graph_->stageNames();
  {
    MutexLock lock(latency_mutex_);  // no other thread yet: for the analysis' sake
    stage_ms_.assign(stage_names_.size(), {});
  }
  {
    MutexLock lock(latest_mutex_);
    latest_frames_.assign(n, {});
    latest_seq_.assign(n, 0);
  }
  // Every set to the store first (it takes references, never waits), then to the stages.
  assembler_ = std::make_unique<FrameSetAssembler>(
      ao,
      [this](FrameSet&& s) {
        if (std::none_of(s.frames.begin(), s.frames.end(),
                         [](const FrameRef& f) { return static_cast<bool>(f.buffer); }))
          empty_++;
        if (store_) store_->submit(s);
        if (latest_mutex_.try_lock()) {
          MutexLock lock(latest_mutex_, std::adopt_lock);
          for (size_t c = 0; c < s.frames.size() && c < latest_frames_.size(); ++c)
            if (s.frames[c].buffer) {
              latest_frames_[c] = s.frames[c];
              latest_seq_[c] = s.seq;
            }
        }
        graph_->submit(std::move(s));
      },
      camera_counters_.data());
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
  plan.projector = spec.projector.value_or(config_.projector);
  plan.projector_every = spec.projector_every > 0 ? spec.projector_every : config_.projector_every;
  plan.realtime = config_.realtime;
  plan.arm_ns = static_cast<int64_t>(config_.arm_ms) * 1000000;
  scheduler_->start(plan);
  rate_hz_ = spec.rate_hz;
  state_ = SessionState::kRunning;
  if (recorder_) {
    try {
      recorder_->writeManifest(manifest());
    } catch (const std::exception& e) {
      spdlog::warn("session {}: {} (written again every second)", spec_.name, e.what());
    }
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
    if (store_) {
      // Drops logged at most once a second, with their causes.
      const store::StoreStats st = store_->stats();
      if (st.dropped() > logged_drops_) {
        spdlog::warn(
            "session {}: the store dropped {} frame sets in the last second ({} in all: "
            "{} store_backlog, {} storage_failed, {} write_failed){}",
            spec_.name, st.dropped() - logged_drops_, st.dropped(), st.dropped_backlog,
            st.dropped_failed, st.dropped_write, st.failure.empty() ? "" : "; " + st.failure);
        logged_drops_ = st.dropped();
      }
    }
    try {
      recorder_->writeManifest(manifest());
    } catch (const std::exception& e) {
      spdlog::warn("session {}: manifest: {}", spec_.name, e.what());
    }
  }
}

void Session::checkStorage() const {
  const store::Codec codec = spec_.codec.value_or(config_.store_codec);
  // Can the roots hold the session? Each root takes its cameras' share; raw sizes (lz4 is
  // usually smaller, never promised).
  std::vector<fs::path> roots = {config_.storage_root};
  roots.insert(roots.end(), config_.store_roots.begin(), config_.store_roots.end());
  std::vector<uint64_t> per_set(roots.size(), 0);
  for (size_t c = 0; c < config_.cameras.size(); ++c) {
    const CameraConfig& cc = config_.cameras[c].config;
    per_set[c % roots.size()] += store::recordBytes(static_cast<uint64_t>(cc.width) * cc.height *
                                                    bytesPerPixel(cc.pixel_format));
  }
  for (size_t r = 0; r < roots.size(); ++r) {
    fs::path at = roots[r];  // a root not made yet: the filesystem it will be on
    while (!fs::exists(at) && at.has_parent_path() && at != at.parent_path())
      at = at.parent_path();
    struct statvfs v {};
    if (::statvfs(at.c_str(), &v) != 0 || per_set[r] == 0) continue;
    const double free = static_cast<double>(v.f_bavail) * v.f_frsize;
    const double sets_fit = free / per_set[r];
    if (spec_.frames > 0) {
      const double need = static_cast<double>(per_set[r]) * spec_.frames;
      spdlog::info("session {}: storage root {}: {:.2f} GB needed for {} sets, {:.2f} GB free",
                   spec_.name, roots[r].string(), need / 1e9, spec_.frames, free / 1e9);
      if (need > free && codec == store::Codec::kRaw)
        throw std::runtime_error(fmt::format(
            "root {} has {:.2f} GB free; {} sets need {:.2f} GB (record fewer frames, add "
            "store.roots or use lz4)",
            roots[r].string(), free / 1e9, spec_.frames, need / 1e9));
      if (need > free)
        spdlog::warn(
            "session {}: storage root {} holds {:.0f} sets uncompressed; lz4 must "
            "reach {:.2f}x for all {}",
            spec_.name, roots[r].string(), sets_fit, need / free, spec_.frames);
    } else if (spec_.rate_hz > 0) {
      spdlog::info("session {}: storage root {}: room for {:.1f} min at {} Hz ({:.2f} GB free)",
                   spec_.name, roots[r].string(), sets_fit / spec_.rate_hz / 60, spec_.rate_hz,
                   free / 1e9);
    }
  }
}

void Session::openStore() {
  store::StoreOptions o;
  o.session = dir_;
  o.extra_roots = config_.store_roots;
  for (const auto& e : config_.cameras)
    o.cameras.push_back(e.config.name);
  o.codec = spec_.codec.value_or(config_.store_codec);
  o.segment_bytes = config_.store_segment_mb << 20;
  o.budget_bytes = config_.store_budget_mb << 20;
  o.compress_threads = config_.store_compress_threads;
  o.direct_io = config_.store_direct_io;
  o.sync_interval_ms = config_.store_sync_ms;
  store_ = std::make_unique<store::SessionStore>(std::move(o));
}

bool Session::waitTriggers(int64_t timeout_ms) {
  const int64_t until = monotonicNowNs() + timeout_ms * 1000000;
  while (scheduler_ && !scheduler_->finished()) {
    if (store_ && !store_->failure().empty()) return true;
    if (monotonicNowNs() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

void Session::trigger() {
  if (state_ == SessionState::kRunning && scheduler_) scheduler_->trigger();
}

void Session::setRate(double hz) {
  if (state_ != SessionState::kRunning || !scheduler_) return;
  if (spec_.duration_s > 0) {
    // A session of a duration keeps it: the pulses still to come are the time left at the new
    // rate (none timed at rate 0, when the controller ends it by the clock).
    const int64_t end_ns = started_ns_ + static_cast<int64_t>(config_.arm_ms) * 1000000 +
                           static_cast<int64_t>(spec_.duration_s * 1e9);
    const double left_s = std::max<double>(0, (end_ns - monotonicNowNs()) / 1e9);
    const uint64_t sent = scheduler_->pulses();
    // (a count already reached ends the session: its time is up)
    scheduler_->setCount(
        hz > 0 ? std::max<uint64_t>(1, sent + static_cast<uint64_t>(std::floor(left_s * hz))) : 0);
  }
  scheduler_->setRate(hz);
  rate_hz_ = hz;
  spdlog::info("session {}: trigger rate {} Hz", spec_.name, hz);
}

double Session::elapsedSeconds() const {
  if (started_ns_ == 0) return 0;
  const int64_t end = stopped_ns_.load() ? stopped_ns_.load() : monotonicNowNs();
  return (end - started_ns_) / 1e9;
}

std::vector<std::string> Session::stageNames() const {
  return stage_names_;
}

std::vector<StageLatency> Session::stageLatency() const {
  std::vector<StageLatency> out;
  MutexLock lock(latency_mutex_);
  for (size_t i = 0; i < stage_names_.size(); ++i) {
    StageLatency l;
    l.stage = stage_names_[i];
    std::vector<float> v(stage_ms_[i].begin(), stage_ms_[i].end());
    l.count = v.size();
    if (!v.empty()) {
      std::sort(v.begin(), v.end());
      auto at = [&](double q) {
        return v[std::min(v.size() - 1, static_cast<size_t>(std::ceil(q * v.size())) - 1)];
      };
      l.p50_ms = at(0.5);
      l.p99_ms = at(0.99);
    }
    out.push_back(l);
  }
  return out;
}

bool Session::latestFrame(int camera, LatestFrame* out) const {
  if (state_ != SessionState::kRunning) return false;
  MutexLock lock(latest_mutex_);
  if (camera < 0 || static_cast<size_t>(camera) >= latest_frames_.size() ||
      !latest_frames_[camera].buffer)
    return false;
  // A copy: the caller may outlive the camera's buffer pool (a session stopping, a camera
  // reconfigured); the assembler never waits for this lock.
  const PooledBuffer& b = *latest_frames_[camera].buffer.get();
  out->width = b.width;
  out->height = b.height;
  out->format = b.format;
  out->seq = latest_seq_[camera];
  out->pixels.assign(b.data,
                     b.data + static_cast<size_t>(b.width) * b.height * bytesPerPixel(b.format));
  return true;
}

std::shared_ptr<const FrameSetResult> Session::recentOneshot(uint64_t seq) const {
  MutexLock lock(latency_mutex_);
  for (auto it = recent_oneshot_.rbegin(); it != recent_oneshot_.rend(); ++it)
    if (seq == 0 || (*it)->seq == seq) return *it;
  return nullptr;
}

void Session::stop() {
  const SessionState s = state_.load();
  if (s != SessionState::kRunning && !(s == SessionState::kFailed && assembler_)) return;
  // Once: a later call (the destructor) must not stop the cameras a next session streams.
  if (stopped_) return;
  stopped_ = true;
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
  {
    // Previews end with the session: the buffers go back before the cameras stop.
    MutexLock lock(latest_mutex_);
    for (auto& f : latest_frames_)
      f = FrameRef();
  }
  graph_->drain();
  if (store_) {
    // Before the cameras stop: the store still holds their buffers.
    store_->finish();  // every set has its fate now
    const std::string failure = store_->failure();
    if (!failure.empty() && state_ == SessionState::kStopping) {
      error_ = "storage: " + failure;
      state_ = SessionState::kFailed;
      spdlog::error("session {}: {}", spec_.name, error_);
    }
  }
  for (auto& cam : rig_->cameras)
    if (cam->state() == CameraState::kStreaming || cam->state() == CameraState::kLost) cam->stop();
  stopped_ns_ = monotonicNowNs();
  monitor_quit_ = true;
  if (monitor_.joinable()) monitor_.join();
  // The session says it is finished (or failed) only once its files are final: whoever sees the
  // state may read them at once.
  final_state_ = state_ == SessionState::kStopping ? SessionState::kFinished : state_.load();
  bus_.closeAll();
  if (recorder_) {
    // The space held back since the start takes the last tables' lines and the manifest even
    // when the frames filled the disk.
    recorder_->releaseReserve();
    recorder_->finish();
    try {
      recorder_->writeManifest(manifest());
    } catch (const std::exception& e) {
      // Never out of stop(): what was recorded stays, and the error says why the manifest lags.
      if (error_.empty()) error_ = e.what();
      final_state_ = SessionState::kFailed;
      spdlog::error("session {}: {}", spec_.name, e.what());
      try {
        recorder_->writeManifest(manifest());  // smaller now? one more try, with the error
      } catch (const std::exception&) {
      }
    }
  }
  state_ = *final_state_;
  const SessionCounts c = counts();
  spdlog::info(
      "session {}: {}: {} triggers, {} complete, {} partial; {} processed, {} skipped{}",
      spec_.name, toString(state_.load()), pulses, c.complete, c.partial, c.processed(), c.skipped,
      store_ ? fmt::format("; {} recorded, {} dropped by the store", c.recorded, c.store_dropped)
             : std::string());
}

void Session::onResult(FrameSetResult&& r) {
  switch (r.outcome) {
    case SetOutcome::kComplete:
      complete_++;
      break;
    case SetOutcome::kPartial:
      partial_++;
      break;
  }
  if (!r.processed) skipped_++;
  r.session = spec_.name;
  auto ptr = std::make_shared<const FrameSetResult>(std::move(r));
  {
    MutexLock lock(latency_mutex_);
    latencies_ms_.push_back((ptr->processed_ns - ptr->trigger_ns) / 1e6);
    for (size_t i = 0; i < ptr->stage_ms.size() && i < stage_ms_.size(); ++i) {
      stage_ms_[i].push_back(ptr->stage_ms[i]);
      if (stage_ms_[i].size() > kStageWindow) stage_ms_[i].pop_front();
    }
    if (ptr->oneshot) {
      bool any = false;
      for (const auto& v : ptr->oneshot->views)
        any = any || v.decoded;
      if (any) {
        recent_oneshot_.push_back(ptr);
        if (recent_oneshot_.size() > kRecentOneshot) recent_oneshot_.pop_front();
      }
    }
  }
  if (recorder_) recorder_->record(ptr);
  bus_.publish(ptr);
  if (daemon_bus_) {
    // Subscribers of the daemon (gRPC streams) may hold results a long time: they get the
    // one-shot stage's summary, not its range images (~100 MB a set), which go back to the
    // stage's pool.
    if (ptr->oneshot) {
      auto light = std::make_shared<FrameSetResult>(*ptr);
      light->oneshot_summary = summarize(*ptr->oneshot);
      light->oneshot.reset();
      daemon_bus_->publish(light);
    } else {
      daemon_bus_->publish(ptr);
    }
  }
  results_++;
}

SessionCounts Session::counts() const {
  SessionCounts c;
  c.pulses = scheduler_ ? scheduler_->pulses() : 0;
  c.missed = scheduler_ ? scheduler_->missed() : 0;
  c.empty = empty_;
  c.complete = complete_;
  c.partial = partial_;
  c.skipped = skipped_;
  c.results = results_;
  if (store_) {
    const store::StoreStats st = store_->stats();
    c.recorded = st.recorded;
    c.store_dropped = st.dropped();
  }
  return c;
}

std::vector<SessionLoss> Session::losses() const {
  std::vector<SessionLoss> out;
  const SessionCounts c = counts();
  if (c.missed > 0)
    out.push_back({c.missed, "trigger_missed",
                   fmt::format("{} trigger deadlines missed: the trigger thread was held past them "
                               "(a stopped process or a stalled machine) and no frame set was "
                               "taken for them",
                               c.missed)});
  if (const uint64_t f = rig_->trigger ? rig_->trigger->failed() - trigger_failed_at_start_ : 0)
    out.push_back(
        {f, "trigger_failed",
         fmt::format("{} trigger pulses could not be sent on {}", f, rig_->trigger->describe())});
  const SessionState now = state_.load();
  const bool over = now == SessionState::kFinished || now == SessionState::kFailed;
  if (over && c.complete + c.partial < c.pulses)
    out.push_back({c.pulses - c.complete - c.partial, "not_assembled",
                   fmt::format("{} triggers left no frame set (the session stopped before their "
                               "deadline passed)",
                               c.pulses - c.complete - c.partial)});
  if (c.partial > 0) {
    // Which cameras were missing, and what their drivers counted.
    std::string who;
    size_t named = 0, more = 0;
    for (size_t i = 0; i < rig_->cameras.size() && assembler_; ++i) {
      const uint64_t sets = c.complete + c.partial,
                     got = assembler_->framesMatched(static_cast<int>(i));
      if (got >= sets) continue;
      if (named == 8) {
        ++more;
        continue;
      }
      const CameraCounts k = cameraCounters(i);
      std::string causes;
      for (const auto& [n, v] :
           {std::pair{"timeouts", k.timeouts}, std::pair{"incomplete", k.incomplete},
            std::pair{"underruns", k.underruns}, std::pair{"dropped", k.dropped},
            std::pair{"late", k.late}, std::pair{"malformed", k.malformed}})
        if (v > 0) causes += fmt::format("{}{} {}", causes.empty() ? "" : ", ", v, n);
      if (rig_->cameras[i]->state() == CameraState::kLost)
        causes += causes.empty() ? "lost" : ", lost";
      who +=
          fmt::format("{}{} missing from {}{}", named ? "; " : "", config_.cameras[i].config.name,
                      sets - got, causes.empty() ? "" : " (" + causes + ")");
      ++named;
    }
    if (more) who += fmt::format("; and {} more cameras", more);
    out.push_back({c.partial, "partial",
                   fmt::format("{} frame sets partial{}: {}", c.partial,
                               c.empty ? fmt::format(" ({} without any frame)", c.empty) : "",
                               who.empty() ? "frames missing" : who)});
  }
  if (store_) {
    const store::StoreStats st = store_->stats();
    for (const auto& [cause, n] : {std::pair{store::kDropBacklog, st.dropped_backlog},
                                   std::pair{store::kDropFailed, st.dropped_failed},
                                   std::pair{store::kDropWrite, st.dropped_write}})
      if (n > 0)
        out.push_back({n, cause,
                       fmt::format("{} frame sets not recorded by the store: {}{}", n, cause,
                                   st.failure.empty() ? "" : " (" + st.failure + ")")});
    const uint64_t fated = st.recorded + st.dropped();
    if (over && fated < st.submitted)
      out.push_back({st.submitted - fated, "store_unknown",
                     fmt::format("{} frame sets submitted to the store have no fate yet",
                                 st.submitted - fated)});
  }
  return out;
}

std::vector<double> Session::latenciesMs() const {
  MutexLock lock(latency_mutex_);
  return latencies_ms_;
}

nlohmann::json Session::manifest() const {
  using nlohmann::json;
  json m;
  m["format"] = "handscan-session/1";
  m["name"] = spec_.name;
  const SessionState state = final_state_.value_or(state_.load());
  m["state"] = toString(state);
  if (!error_.empty()) m["error"] = error_;
  const std::time_t wall = std::chrono::system_clock::to_time_t(started_wall_);
  char buf[64];
  std::strftime(buf, sizeof buf, "%FT%TZ", std::gmtime(&wall));
  m["started_utc"] = buf;
  m["clocks"] = {{"host", "CLOCK_MONOTONIC, ns"}, {"camera", "the camera's timestamp, ns"}};
  m["started_host_ns"] = started_ns_;
  if (const int64_t stopped = stopped_ns_.load()) m["stopped_host_ns"] = stopped;
  m["spec"] = {{"frames", spec_.frames},
               {"rate_hz", spec_.rate_hz},
               {"duration_s", spec_.duration_s},
               {"raw_frames", spec_.raw_frames},
               {"codec", store::toString(spec_.codec.value_or(config_.store_codec))}};
  if (rate_hz_.load() != spec_.rate_hz) m["spec"]["rate_hz_last"] = rate_hz_.load();
  m["started_by"] = spec_.started_by;
  m["metadata"] = spec_.metadata;
  std::error_code ec;
  m["config"] = {{"path", config_.source.empty() ? "" : fs::absolute(config_.source, ec).string()},
                 {"copy", "config.yaml"}};
  if (!config_.sim_clip.empty()) {
    // The sim cameras serve pose (seq % poses) of the clip for trigger seq: what offline tools
    // compare a recorded set with.
    m["sim"] = {{"clip", fs::absolute(config_.sim_clip, ec).string()},
                {"poses_served", rig_->sim_source ? rig_->sim_source->poses() : 0},
                {"pose_of_seq", "seq % poses_served"}};
  }
  m["stages"] = spec_.stages.value_or(config_.stages);
  m["calibration"] = config_.calibration.empty() ? "" : "calibration.yaml";
  m["trigger"] = {{"line", rig_->trigger ? rig_->trigger->describe() : ""},
                  {"projector", toString(spec_.projector.value_or(config_.projector))}};
  const SessionCounts c = counts();
  if (scheduler_) {
    const LatenessStats l = scheduler_->lateness();
    m["trigger"]["pulses"] = c.pulses;
    m["trigger"]["missed_deadlines"] = c.missed;
    m["trigger"]["failed_pulses"] =
        rig_->trigger ? rig_->trigger->failed() - trigger_failed_at_start_ : 0;
    m["trigger"]["realtime"] = scheduler_->realtime();
    m["trigger"]["lateness_us"] = {{"p50", l.p50_us}, {"p99", l.p99_us}, {"max", l.max_us}};
    // How long the thread was held past a deadline it then skipped (0: none skipped).
    m["trigger"]["longest_hold_ms"] = static_cast<double>(scheduler_->longestHoldNs()) / 1e6;
    // Pulses the standby fired while the trigger thread's CPU was held (2 ms late each).
    m["trigger"]["standby_pulses"] = scheduler_->standbyFired();
  }
  m["frame_sets"] = {{"complete", c.complete},
                     {"partial", c.partial},
                     {"without_frames", c.empty},
                     {"processed", c.processed()},
                     {"skipped_by_stages", c.skipped}};
  if (store_) m["store"] = storeManifest();
  // Every set not taken or not recorded whole, by cause: what the exit status stands on.
  json losses = json::array();
  for (const SessionLoss& l : this->losses())
    losses.push_back({{"sets", l.sets}, {"cause", l.cause}, {"why", l.why}});
  m["incomplete"] = !losses.empty();
  m["losses"] = losses;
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
    const CameraCounts k = cameraCounters(i);
    json counters = json::object();
    for (const auto& f : kCameraCounterFields)
      counters[f.name] = k.*f.count;
    const CameraEntry& e = config_.cameras[i];
    cams.push_back(
        {{"name", e.config.name},
         {"serial", cam.serial()},
         {"driver", e.driver},
         {"role", toString(e.role)},
         {"state", toString(cam.state())},
         {"pulses_sent", c.pulses},
         {"frames_received", assembler_ ? assembler_->framesMatched(static_cast<int>(i)) : 0},
         {"counters", counters}});
  }
  m["cameras"] = cams;
  m["files"] = {{"triggers", "triggers.csv"},
                {"frame_sets", "framesets.csv"},
                {"frame_stats", "results/frame_stats.csv"},
                {"config", "config.yaml"}};
  if (store_) {
    m["files"]["store_layout"] = "store.json";
    m["files"]["set_commit_log"] = "sets.jsonl";
    m["files"]["frames"] = "frames/<camera>/seg_NNNNNN.hsr (docs/session-format.md)";
  }
  // Once the session is over: every file it holds, with its size.
  const SessionState st = state;
  if ((st == SessionState::kFinished || st == SessionState::kFailed) && fs::is_directory(dir_)) {
    json all = json::object();
    for (const auto& e : fs::recursive_directory_iterator(dir_, ec))
      if (e.is_regular_file(ec) && e.path().filename() != "manifest.json" &&
          e.path().filename() != "manifest.json.tmp")
        all[fs::relative(e.path(), dir_, ec).string()] = e.file_size(ec);
    m["files"]["all"] = all;
  }
  return m;
}

nlohmann::json Session::storeManifest() const {
  using nlohmann::json;
  const store::StoreStats s = store_->stats();
  json roots = json::array();
  for (const auto& r : s.roots)
    roots.push_back({{"path", r.path.string()},
                     {"direct_io", r.direct_io},
                     {"bytes_written", r.bytes_written},
                     {"free_bytes", r.free_bytes},
                     {"failure", r.failure}});
  return {
      {"codec", store::toString(store_->layout().codec)},
      {"sets_recorded", s.recorded},
      {"sets_dropped", s.dropped()},
      {"dropped_by_cause",
       {{store::kDropBacklog, s.dropped_backlog},
        {store::kDropFailed, s.dropped_failed},
        {store::kDropWrite, s.dropped_write}}},
      {"frames_written", s.frames_written},
      {"raw_bytes", s.raw_bytes},
      {"payload_bytes", s.payload_bytes},
      {"disk_bytes", s.disk_bytes},
      {"codec_ratio", s.payload_bytes ? static_cast<double>(s.raw_bytes) / s.payload_bytes : 1.0},
      {"sustained_mb_s", s.seconds > 0 ? s.disk_bytes / 1e6 / s.seconds : 0.0},
      {"held_peak_mb", s.held_peak_bytes / 1e6},
      {"queued_peak_sets", s.queued_peak_sets},
      {"budget_mb", config_.store_budget_mb},
      {"budget_sets", budget_sets_},
      {"compress_cpu_s", s.compress_cpu_s},
      {"write_cpu_s", s.write_cpu_s},
      {"failure", s.failure},
      {"roots", roots}};
}

}  // namespace handscan
