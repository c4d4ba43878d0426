// The rig as a service: one configured rig, at most one session at a time, and everything the
// gRPC services (grpc_service.h) and the metrics page ask of them. No gRPC server code here:
// every call returns a handscan.v1 message or throws ServiceError with the status it maps to.
//
// Control is held by one operator at a time: the first changing call takes it when nobody
// holds it (held until that session ends), takeControl() takes it until releaseControl(). A
// changing call from anyone else fails with kFailedPrecondition naming the holder. Control
// calls run one at a time; a rejected call changes nothing.
//
// A housekeeping thread samples the cameras' counters (fps), and stops a session once its
// triggers have gone out, its duration has passed, or its storage failed.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <stop_token>
#include <string>
#include <thread>
#include <vector>

#include "core/mutex.h"
#include "daemon/daemon_config.h"
#include "daemon/result_bus.h"
#include "daemon/rig_factory.h"
#include "daemon/service/camera_rates.h"
#include "daemon/service/control_hold.h"
#include "daemon/service/requests.h"
#include "daemon/service/status_parts.h"
#include "daemon/session.h"
#include "handscan/v1/control.pb.h"
#include "handscan/v1/monitor.pb.h"
#include "handscan/v1/results.pb.h"

namespace handscan::service {

// \context Every function is \threadsafe; the control calls take turns.
class RigController {
 public:
  // Takes the rig (built from `config`); starts the housekeeping thread.
  RigController(DaemonConfig config, std::unique_ptr<RigDevices> rig);
  ~RigController();  // stops a running session (everything it recorded is kept)

  // Control. `who` is the caller's name (token name, or what the client says).
  v1::Rig rig() const;
  v1::ControlHolder takeControl(const std::string& who, bool force);
  v1::ControlHolder releaseControl(const std::string& who);
  v1::SessionInfo startSession(const std::string& who, const v1::StartSessionRequest& request);
  v1::SessionInfo stopSession(const std::string& who);
  v1::TriggerReply trigger(const std::string& who, const v1::TriggerRequest& request);
  v1::SetTriggerRateReply setTriggerRate(const std::string& who,
                                         const v1::SetTriggerRateRequest& request);
  v1::SetCameraSettingsReply setCameraSettings(const std::string& who,
                                               const v1::SetCameraSettingsRequest& request);
  v1::ListSessionsReply listSessions() const;
  // The steps of the newest rate test (`handscanctl ratetest`: transient sessions whose
  // metadata `ratetest` names the sweep), in the order they ran; empty when none ran since the
  // daemon started.
  v1::ListSessionsReply lastRatetest() const;
  v1::SessionInfo session(const std::string& name) const;
  v1::CheckReport check(const std::string& who, const v1::CheckRequest& request);

  // Monitor.
  v1::Status status() const;

  // Results: every session's results go to this bus, which outlives sessions.
  ResultBus& results() { return results_; }
  // Updates that another subscriber (the web page's event streams) did not deliver to a slow
  // reader: counted in Status.drops.subscriber with the result streams'. \threadsafe
  void countSubscriberDrops(uint64_t n) { other_subscriber_drops_.fetch_add(n); }
  std::string sessionName() const;
  const std::vector<std::string>& cameraNames() const { return camera_names_; }
  v1::Preview preview(const v1::GetPreviewRequest& request) const;
  v1::Mesh mesh(const v1::GetMeshRequest& request) const;

  // For the daemon: stop everything (SIGTERM); healthy() is false once housekeeping stalls.
  void shutdown();
  bool healthy() const;
  bool sessionRunning() const;

 private:
  void housekeeping(std::stop_token stop);
  void checkTriggerLiveness();  // housekeeping thread
  // Throws unless `who` may change things (taking an implicit hold when nobody holds it).
  void requireControl(const std::string& who) ABSL_EXCLUSIVE_LOCKS_REQUIRED(control_mutex_);
  // An implicit hold ends (after its call, or its session).
  void endImplicitHold() ABSL_EXCLUSIVE_LOCKS_REQUIRED(control_mutex_);
  // hold_ copied for status() and rig(), which never wait for a control call.
  void showHolder() ABSL_EXCLUSIVE_LOCKS_REQUIRED(control_mutex_);
  void endSessionLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(control_mutex_);  // stops the session
  v1::SessionInfo infoOf(const Session& s) const { return sessionInfoOf(s, config_.store_codec); }
  int cameraIndex(const std::string& name_or_index, const std::string& field) const;

  DaemonConfig config_;
  std::unique_ptr<RigDevices> rig_;
  std::vector<std::string> camera_names_;
  const std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();

  mutable Mutex control_mutex_;  // control calls, one at a time
  std::shared_ptr<Session> session_ ABSL_GUARDED_BY(control_mutex_);  // running, or the last one
  bool session_transient_ ABSL_GUARDED_BY(control_mutex_) = false;
  ControlHold hold_ ABSL_GUARDED_BY(control_mutex_);

  mutable Mutex state_mutex_;  // what status() reads without waiting for a control call
  // Transient sessions that ended, newest last (at most 256), and whether shown_ is one.
  std::deque<v1::SessionInfo> transient_done_ ABSL_GUARDED_BY(state_mutex_);
  bool shown_transient_ ABSL_GUARDED_BY(state_mutex_) = false;
  // session_ once started: readers never see one starting.
  std::shared_ptr<Session> shown_ ABSL_GUARDED_BY(state_mutex_);
  // hold_'s holder, for status() (which never waits for control).
  std::string holder_shown_ ABSL_GUARDED_BY(state_mutex_);
  int64_t holder_since_shown_ ABSL_GUARDED_BY(state_mutex_) = 0;
  std::deque<CounterSample> samples_ ABSL_GUARDED_BY(state_mutex_);  // cameras' counters, last 2 s
  Health health_ ABSL_GUARDED_BY(state_mutex_);                      // from samples_

  ResultBus results_;
  std::atomic<uint64_t> other_subscriber_drops_{0};
  mutable Mutex calibration_mutex_;
  // For GetMesh, loaded on first use.
  mutable std::optional<RigCalibration> calibration_ ABSL_GUARDED_BY(calibration_mutex_);
  std::atomic<int64_t> housekeeping_beat_ns_{0};
  // The housekeeping thread sleeps on wake_ between beats; shutdown() requests its stop, which
  // wakes it at once (no lost wake-up: condition_variable_any waits on the stop token).
  std::mutex housekeeping_mutex_;  // guards nothing: wake_ waits on it
  std::condition_variable_any wake_;
  std::jthread housekeeping_;
  std::thread ender_;  // stops a session that ended by itself
  std::atomic<bool> ending_{false};
  // Trigger liveness (housekeeping thread; trigger_stalled_ read by healthy()).
  uint64_t last_pulses_ = 0;
  uint64_t missed_logged_ = 0;  // the scheduler's missed() at the last skip logged
  int64_t pulses_moved_ns_ = 0;
  std::atomic<bool> trigger_stalled_{false};
};

}  // namespace handscan::service
