#include "daemon/service/rig_controller.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/printable.h"
#include "daemon/service/preflight.h"
#include "daemon/service/result_encoding.h"
#include "daemon/stages.h"
#include "store/catalogue.h"
#include "store/manifest.h"

namespace handscan::service {
namespace fs = std::filesystem;

namespace {

int64_t unixNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

RigController::RigController(DaemonConfig config, std::unique_ptr<RigDevices> rig)
    : config_(std::move(config)), rig_(std::move(rig)) {
  for (const auto& e : config_.cameras)
    camera_names_.push_back(e.config.name);
  housekeeping_beat_ns_ = monotonicNowNs();
  housekeeping_ = std::jthread([this](std::stop_token stop) { housekeeping(stop); });
}

RigController::~RigController() {
  shutdown();
}

void RigController::shutdown() {
  {
    MutexLock lock(control_mutex_);
    if (session_) endSessionLocked();
  }
  if (ender_.joinable()) ender_.join();
  housekeeping_.request_stop();
  if (housekeeping_.joinable()) housekeeping_.join();
  if (ender_.joinable()) ender_.join();
  results_.closeAll();
}

bool RigController::healthy() const {
  // Housekeeping beats every 100 ms (a session's stop runs on its own thread), and says when a
  // timed session's trigger thread has stalled.
  return monotonicNowNs() - housekeeping_beat_ns_.load() < 30'000'000'000 && !trigger_stalled_;
}

void RigController::checkTriggerLiveness() {
  std::shared_ptr<Session> s;
  {
    MutexLock lock(state_mutex_);
    s = shown_;
  }
  const int64_t now = monotonicNowNs();
  if (!s || s->state() != SessionState::kRunning || s->rate() <= 0) {
    missed_logged_ = 0;
    last_pulses_ = 0;
    pulses_moved_ns_ = now;
    trigger_stalled_ = false;
    return;
  }
  // Each skip in the log, with when it was and how long the thread was held: a machine that
  // holds every real-time thread (a VM's vCPU, an SMI) shows in the same moments elsewhere.
  if (const TriggerScheduler* t = s->scheduler()) {
    const TriggerMiss m = t->lastMiss();
    if (m.missed > missed_logged_) {
      spdlog::warn(
          "session {}: {} trigger deadline(s) skipped at {:.3f} s (CLOCK_MONOTONIC): the trigger "
          "thread was held {:.1f} ms past the deadline; {} in the session",
          s->spec().name, m.missed - missed_logged_, static_cast<double>(m.seen_ns) / 1e9,
          static_cast<double>(m.held_ns) / 1e6, m.missed);
      missed_logged_ = m.missed;
    }
  }
  const uint64_t pulses = s->counts().pulses;
  if (pulses != last_pulses_) {
    last_pulses_ = pulses;
    pulses_moved_ns_ = now;
    return;
  }
  // Ten periods and 10 s with no pulse where the rate wants one: the trigger thread is stuck.
  const double allowed_s = 10 + 10 / s->rate();
  if (!trigger_stalled_ && (now - pulses_moved_ns_) / 1e9 > allowed_s) {
    trigger_stalled_ = true;
    spdlog::error("session {}: no trigger pulse for {:.0f} s at {} Hz: the trigger thread is stuck",
                  s->spec().name, (now - pulses_moved_ns_) / 1e9, s->rate());
  }
}

bool RigController::sessionRunning() const {
  MutexLock lock(state_mutex_);
  return shown_ && shown_->state() == SessionState::kRunning;
}

void RigController::housekeeping(std::stop_token stop) {
  while (!stop.stop_requested()) {
    {
      std::unique_lock lk(housekeeping_mutex_);
      // Returns at the beat or at once when the stop is requested.
      wake_.wait_for(lk, stop, std::chrono::milliseconds(100), [] { return false; });
    }
    if (stop.stop_requested()) break;
    housekeeping_beat_ns_ = monotonicNowNs();
    CounterSample s;
    s.at = std::chrono::steady_clock::now();
    for (const auto& c : rig_->cameras) {
      s.cameras.push_back(read(c->counters()));
      s.states.push_back(c->state());
    }
    {
      MutexLock lock(state_mutex_);
      if (shown_ && shown_->state() == SessionState::kRunning) s.pulses = shown_->counts().pulses;
      keepLastSeconds(samples_, std::move(s));
      health_ = rigHealth(samples_, rig_->cameras.size());
    }
    checkTriggerLiveness();
    // A session ends by itself once its triggers are out, its time is up or its disk failed; on
    // its own thread, so that the beat (the watchdog's) goes on while the store finishes.
    if (ending_.load()) continue;
    if (!control_mutex_.try_lock()) continue;
    MutexLock lock(control_mutex_, std::adopt_lock);
    if (!session_ || session_->state() != SessionState::kRunning) continue;
    // A session of a duration at rate 0 (manual, or set to 0) ends by the clock; at a rate its
    // pulse count says when (Session::setRate keeps it to the duration).
    const double duration = session_->rate() > 0 ? 0 : session_->spec().duration_s;
    if (session_->waitTriggers(0) || (duration > 0 && session_->elapsedSeconds() >= duration)) {
      if (ender_.joinable()) ender_.join();
      ending_ = true;
      ender_ = std::thread([this] {
        MutexLock l(control_mutex_);
        endSessionLocked();
        ending_ = false;
      });
    }
  }
}

void RigController::showHolder() {
  MutexLock lock(state_mutex_);
  holder_shown_ = hold_.holder();
  holder_since_shown_ = hold_.sinceUnixNs();
}

void RigController::requireControl(const std::string& who) {
  hold_.require(who, unixNowNs());
  showHolder();
}

void RigController::endImplicitHold() {
  hold_.endImplicit(unixNowNs());
  showHolder();
}

v1::ControlHolder RigController::takeControl(const std::string& who, bool force) {
  MutexLock lock(control_mutex_);
  const std::string from = hold_.take(who, force, unixNowNs());
  if (!from.empty()) spdlog::warn("control: {} took control from {}", who, from);
  showHolder();
  v1::ControlHolder h;
  h.set_holder(hold_.holder());
  h.set_since_unix_ns(hold_.sinceUnixNs());
  return h;
}

v1::ControlHolder RigController::releaseControl(const std::string& who) {
  MutexLock lock(control_mutex_);
  hold_.checkRelease(who);
  if (session_ && session_->state() == SessionState::kRunning)
    throw ServiceError(
        ErrorCode::kFailedPrecondition,
        "session " + session_->spec().name + " is running: stop it before releasing control");
  hold_.set("", false, unixNowNs());
  showHolder();
  return {};
}

v1::Rig RigController::rig() const {
  v1::Rig r;
  MutexLock cameras_lock(state_mutex_);
  for (size_t i = 0; i < rig_->cameras.size(); ++i) {
    const CameraEntry& e = config_.cameras[i];
    const CameraDevice& d = *rig_->cameras[i];
    v1::Camera* c = r.add_cameras();
    c->set_name(e.config.name);
    c->set_serial(d.serial());
    c->set_role(roleOf(e.role));
    c->set_driver(e.driver);
    c->set_state(cameraStateOf(d.state()));
    c->set_width(e.config.width);
    c->set_height(e.config.height);
    c->set_pixel_format(toString(e.config.pixel_format));
    c->set_exposure_us(e.config.exposure_us);
    c->set_gain_db(e.config.gain_db);
    c->set_white_balance_red(e.config.white_balance_red);
    c->set_white_balance_blue(e.config.white_balance_blue);
  }
  cameras_lock.unlock();
  r.set_trigger(rig_->trigger ? rig_->trigger->describe() : "");
  const fs::path cal = calibrationPath(config_);
  r.set_calibration_file(cal.string());
  std::error_code ec;
  if (!cal.empty() && fs::exists(cal, ec)) {
    const auto t = fs::last_write_time(cal, ec);
    if (!ec)
      r.set_calibration_unix_ns(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                    std::chrono::file_clock::to_sys(t).time_since_epoch())
                                    .count());
  }
  r.set_storage_root(config_.storage_root.string());
  r.set_config_file(config_.source.empty() ? "" : fs::absolute(config_.source, ec).string());
  for (const auto& s : config_.stages)
    r.add_stages(s);
  r.set_version(HANDSCAN_VERSION);
  MutexLock lock(state_mutex_);
  r.mutable_control()->set_holder(holder_shown_);
  r.mutable_control()->set_since_unix_ns(holder_since_shown_);
  return r;
}

v1::SessionInfo RigController::startSession(const std::string& who,
                                            const v1::StartSessionRequest& q) {
  // Every argument first: a refused request changes nothing, control included.
  const SessionSpec spec = sessionSpecOf(q, who);
  MutexLock lock(control_mutex_);
  if (session_ && session_->state() == SessionState::kRunning)
    throw ServiceError(ErrorCode::kFailedPrecondition,
                       "session " + session_->spec().name + " is running; stop it first");
  if (!hold_.holder().empty() && hold_.holder() != who) requireControl(who);
  if (spec.record && fs::exists(config_.storage_root / "sessions" / spec.name))
    throw ServiceError(ErrorCode::kAlreadyExists, "name: session '" + spec.name +
                                                      "' already exists in " +
                                                      (config_.storage_root / "sessions").string());
  auto s = std::make_shared<Session>(config_, rig_.get());
  s->alsoPublishTo(&results_);
  try {
    s->start(spec);
  } catch (const SessionError& e) {
    const std::string what = e.what();
    throw ServiceError(what.rfind("storage:", 0) == 0 ? ErrorCode::kResourceExhausted
                                                      : ErrorCode::kFailedPrecondition,
                       what);
  }
  requireControl(who);
  std::shared_ptr<Session> old = std::exchange(session_, s);
  session_transient_ = q.transient();
  {
    MutexLock l(state_mutex_);
    old = std::exchange(shown_, s);
    if (old && shown_transient_) {
      transient_done_.push_back(infoOf(*old));
      if (transient_done_.size() > 256) transient_done_.pop_front();
    }
    shown_transient_ = q.transient();
  }
  // `old` (stopped long ago) goes once readers let go, outside the state lock.
  spdlog::info("control: {} started session {}", who, spec.name);
  return infoOf(*s);
}

void RigController::endSessionLocked() {
  if (!session_) return;
  // A hold taken implicitly by starting the session ends with it (released first: whoever sees
  // the session finished sees control free).
  endImplicitHold();
  session_->stop();  // once; later calls do nothing
}

v1::SessionInfo RigController::stopSession(const std::string& who) {
  MutexLock lock(control_mutex_);
  if (!session_ || session_->state() != SessionState::kRunning)
    throw ServiceError(ErrorCode::kFailedPrecondition,
                       session_ ? "no session is running (the last, " + session_->spec().name +
                                      ", is " + toString(session_->state()) + ")"
                                : std::string("no session is running"));
  requireControl(who);
  spdlog::info("control: {} stops session {}", who, session_->spec().name);
  endSessionLocked();
  return infoOf(*session_);
}

v1::TriggerReply RigController::trigger(const std::string& who, const v1::TriggerRequest& q) {
  const uint32_t n = triggerCountOf(q);
  MutexLock lock(control_mutex_);
  if (!session_ || session_->state() != SessionState::kRunning)
    throw ServiceError(ErrorCode::kFailedPrecondition,
                       "no session is running: start one (manual or timed) to trigger");
  requireControl(who);
  // Several pulses are spaced by the slowest camera's frame time (exposure, readout, transfer),
  // so that each finds every camera ready.
  double frame_ns = 0;
  for (const auto& e : config_.cameras) {
    const double bytes = static_cast<double>(e.config.width) * e.config.height *
                         bytesPerPixel(e.config.pixel_format);
    const double link = cameraLinkBitsPerSecond(config_, e);
    frame_ns = std::max(frame_ns, (e.config.exposure_us + config_.sim_readout_us) * 1e3 +
                                      (link > 0 ? bytes * 8 / link * 1e9 : 0));
  }
  const auto gap = std::chrono::nanoseconds(static_cast<int64_t>(frame_ns * 1.25) + 1000000);
  const uint64_t before = session_->counts().pulses;
  for (uint32_t i = 0; i < n; ++i) {
    if (i > 0) std::this_thread::sleep_for(gap);
    session_->trigger();
  }
  // The reply counts this call's pulses: the trigger thread raises them within its sleep slice.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(1);
  while (session_->counts().pulses < before + n && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  v1::TriggerReply r;
  r.set_triggers(session_->counts().pulses);
  return r;
}

v1::SetTriggerRateReply RigController::setTriggerRate(const std::string& who,
                                                      const v1::SetTriggerRateRequest& q) {
  checkTriggerRate(q.rate_hz());
  MutexLock lock(control_mutex_);
  if (!session_ || session_->state() != SessionState::kRunning)
    throw ServiceError(ErrorCode::kFailedPrecondition,
                       "no session is running: the rate is set when one starts (rate_hz)");
  requireControl(who);
  session_->setRate(q.rate_hz());
  v1::SetTriggerRateReply r;
  r.set_rate_hz(q.rate_hz());
  return r;
}

int RigController::cameraIndex(const std::string& name, const std::string& field) const {
  return cameraIndexOf(camera_names_, name, field);
}

v1::SetCameraSettingsReply RigController::setCameraSettings(const std::string& who,
                                                            const v1::SetCameraSettingsRequest& q) {
  // Every argument first: a refused request changes nothing, control included.
  const CameraSettingsChange change = cameraSettingsOf(q, config_.cameras);
  const std::vector<int>& which = change.cameras;
  MutexLock lock(control_mutex_);
  if (session_ && session_->state() == SessionState::kRunning)
    throw ServiceError(ErrorCode::kFailedPrecondition,
                       "session " + session_->spec().name +
                           " is running: settings change between sessions, so that one session "
                           "is measured with one set of settings");
  requireControl(who);
  v1::SetCameraSettingsReply reply;
  for (const int c : which) {
    CameraEntry& e = config_.cameras[c];
    const CameraConfig cc = change.apply(e.config);
    v1::CameraSettingResult* r = reply.add_results();
    r->set_camera(cc.name);
    try {
      // Applied to the device now (it says what it refuses), kept for the next sessions.
      CameraDevice& d = *rig_->cameras[c];
      if (d.state() == CameraState::kClosed) d.open();
      d.configure(cc);
      MutexLock l(state_mutex_);  // rig() reads the settings without the control lock
      e.config = cc;
      r->set_ok(true);
    } catch (const std::exception& ex) {
      r->set_ok(false);
      r->set_error(ex.what());
    }
    MutexLock l(state_mutex_);
    r->set_exposure_us(e.config.exposure_us);
    r->set_gain_db(e.config.gain_db);
    r->set_white_balance_red(e.config.white_balance_red);
    r->set_white_balance_blue(e.config.white_balance_blue);
  }
  spdlog::info("control: {} set camera settings on {} cameras", who, which.size());
  endImplicitHold();  // an implicit hold lasts the call
  return reply;
}

v1::ListSessionsReply RigController::listSessions() const {
  v1::ListSessionsReply r;
  std::vector<v1::SessionInfo> all;
  std::shared_ptr<Session> live;
  {
    MutexLock lock(state_mutex_);
    live = shown_;
  }
  for (const fs::path& dir : store::sessionFolders(config_.storage_root)) {
    if (live && live->dir() == dir) {
      all.push_back(infoOf(*live));
    } else if (auto i = sessionInfoInFolder(dir)) {
      all.push_back(*i);
    }
  }
  std::sort(all.begin(), all.end(), [](const v1::SessionInfo& a, const v1::SessionInfo& b) {
    return a.started_unix_ns() != b.started_unix_ns() ? a.started_unix_ns() < b.started_unix_ns()
                                                      : a.name() < b.name();
  });
  for (auto& i : all)
    *r.add_sessions() = std::move(i);
  return r;
}

v1::SessionInfo RigController::session(const std::string& name) const {
  std::shared_ptr<Session> live;
  {
    MutexLock lock(state_mutex_);
    live = shown_;
  }
  if (name.empty()) {
    if (!live) throw ServiceError(ErrorCode::kNotFound, "no session ran since the daemon started");
    return infoOf(*live);
  }
  if (live && live->spec().name == name) return infoOf(*live);
  if (name.find('/') != std::string::npos || name == "." || name == "..")
    invalid("name", "not a session name (got '" + printable(name, 64) + "')");
  if (auto i = sessionInfoInFolder(config_.storage_root / "sessions" / name)) return *i;
  throw ServiceError(ErrorCode::kNotFound, "name: no session '" + printable(name, 64) + "' in " +
                                               (config_.storage_root / "sessions").string());
}

v1::ListSessionsReply RigController::lastRatetest() const {
  std::vector<v1::SessionInfo> all;
  {
    MutexLock lock(state_mutex_);
    all.assign(transient_done_.begin(), transient_done_.end());
    if (shown_ && shown_transient_) all.push_back(infoOf(*shown_));
  }
  v1::ListSessionsReply r;
  std::string sweep;
  for (auto it = all.rbegin(); it != all.rend() && sweep.empty(); ++it)
    if (const auto m = it->metadata().find("ratetest"); m != it->metadata().end())
      sweep = m->second;
  if (sweep.empty()) return r;
  for (const auto& i : all)
    if (const auto m = i.metadata().find("ratetest"); m != i.metadata().end() && m->second == sweep)
      *r.add_sessions() = i;
  return r;
}

std::string RigController::sessionName() const {
  MutexLock lock(state_mutex_);
  return shown_ ? shown_->spec().name : "";
}

v1::CheckReport RigController::check(const std::string& who, const v1::CheckRequest& q) {
  const PreflightOptions o = preflightOf(q);
  MutexLock lock(control_mutex_);
  if (session_ && session_->state() == SessionState::kRunning)
    throw ServiceError(ErrorCode::kFailedPrecondition,
                       "session " + session_->spec().name + " is running: check before a session");
  requireControl(who);
  // An implicit hold lasts the call, whatever its end.
  v1::CheckReport report;
  try {
    report = runPreflight(config_, rig_.get(), o);
  } catch (...) {
    endImplicitHold();
    throw;
  }
  endImplicitHold();
  return report;
}

v1::Status RigController::status() const {
  v1::Status st;
  st.set_time_unix_ns(unixNowNs());
  st.set_daemon_version(HANDSCAN_VERSION);
  st.set_uptime_s(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count());
  std::shared_ptr<Session> s;
  std::vector<double> fps;
  Health health;
  {
    MutexLock lock(state_mutex_);
    s = shown_;
    fps = camerasFps(samples_, rig_->cameras.size());
    health = health_;
  }
  SessionCounts c;
  const bool running = s && s->state() == SessionState::kRunning;
  if (s) {
    *st.mutable_session() = infoOf(*s);
    c = s->counts();
  }
  st.set_session_running(running);
  st.set_trigger_problem(health.trigger);
  uint64_t camera_drops = 0;
  for (size_t i = 0; i < rig_->cameras.size(); ++i) {
    const CameraDevice& d = *rig_->cameras[i];
    const CameraCounts k = s ? s->cameraCounters(i) : read(d.counters());
    v1::CameraStatus* cs = st.add_cameras();
    cs->set_name(camera_names_[i]);
    cs->set_role(roleOf(config_.cameras[i].role));
    cs->set_state(cameraStateOf(d.state()));
    cs->set_fps(fps[i]);
    setCounters(k, cs);
    if (i < health.cameras.size()) cs->set_problem(health.cameras[i]);
    if (s && s->assembler()) {
      const uint64_t sets = c.complete + c.partial,
                     got = s->assembler()->framesMatched(static_cast<int>(i));
      cs->set_missing_in_sets(sets > got ? sets - got : 0);
    }
    camera_drops += k.framesLost();
  }
  if (s && s->scheduler()) {
    setLateness(s->scheduler()->lateness(), st.mutable_trigger_lateness());
  }
  if (running) {
    st.set_trigger_rate_hz(s->rate());
    const uint64_t emitted = c.complete + c.partial;
    st.set_assembler_pending(c.pulses > emitted ? c.pulses - emitted : 0);
    st.set_graph_in_flight(s->graphInFlight());
  }
  if (s)
    for (const auto& l : s->stageLatency()) {
      v1::StageLatency* x = st.add_stages();
      x->set_stage(l.stage);
      x->set_count(l.count);
      x->set_p50_ms(l.p50_ms);
      x->set_p99_ms(l.p99_ms);
    }
  v1::StoreStatus* so = st.mutable_store();
  if (s && s->store()) setStoreStats(s->store()->stats(), running, so);
  std::vector<fs::path> roots = {config_.storage_root};
  roots.insert(roots.end(), config_.store_roots.begin(), config_.store_roots.end());
  for (const auto& r : roots) {
    v1::StorageRoot* x = so->add_roots();
    x->set_path(r.string());
    x->set_free_gb(freeGb(r));
  }
  v1::Drops* d = st.mutable_drops();
  d->set_camera(camera_drops);
  d->set_assembler(c.partial);
  d->set_stage(c.skipped);
  d->set_store(c.store_dropped);
  d->set_subscriber(results_.dropped() + other_subscriber_drops_.load());
  {
    MutexLock lock(state_mutex_);
    st.set_control_holder(holder_shown_);
  }
  st.set_subscribers(static_cast<uint32_t>(results_.subscribers()));
  return st;
}

v1::Preview RigController::preview(const v1::GetPreviewRequest& q) const {
  const int quality = previewQualityOf(q);
  const int c = cameraIndex(q.camera(), "camera");
  std::shared_ptr<Session> s;
  {
    MutexLock lock(state_mutex_);
    s = shown_;
  }
  Session::LatestFrame f;
  if (!s || !s->latestFrame(c, &f))
    throw ServiceError(
        ErrorCode::kFailedPrecondition,
        "camera " + camera_names_[c] + ": no frame yet (previews come from a running session)");
  v1::Preview p = encodePreview(f, quality, q.max_width());
  p.set_camera(camera_names_[c]);
  p.set_seq(f.seq);
  return p;
}

v1::Mesh RigController::mesh(const v1::GetMeshRequest& q) const {
  std::shared_ptr<Session> s;
  {
    MutexLock lock(state_mutex_);
    s = shown_;
  }
  if (!s)
    throw ServiceError(ErrorCode::kFailedPrecondition, "no session ran since the daemon started");
  const auto r = s->recentOneshot(q.seq());
  if (!r)
    throw ServiceError(q.seq() ? ErrorCode::kNotFound : ErrorCode::kFailedPrecondition,
                       q.seq() ? "seq: set " + std::to_string(q.seq()) +
                                     " is not among the last one-shot sets kept"
                               : std::string("no frame set has a one-shot mesh yet (is the "
                                             "oneshot stage running, the projector lit?)"));
  const fs::path cal = calibrationPath(config_);
  if (cal.empty())
    throw ServiceError(ErrorCode::kFailedPrecondition, "no calibration to fuse the views with");
  MutexLock lock(calibration_mutex_);
  if (!calibration_) calibration_ = loadRig(cal);
  return encodeMesh(*r, calibration_->cameras);
}

}  // namespace handscan::service
