// A capture session: Idle → Starting → Running → Stopping → Finished | Failed. It owns the
// trigger schedule, the assembler, the processing graph, the session store (frames) and the
// recorder (tables), and borrows the rig's devices for its lifetime.
//
// Every frame set the assembler emits goes to the store first (when frames are recorded), then
// to the processing graph, which takes the sets it can: recording never depends on the live
// stages. A storage root that fails (disk full, I/O error) ends the session in Failed with an
// error naming the root; everything recorded before stays readable.
#pragma once

#include <atomic>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>

#include "core/mutex.h"
#include "daemon/daemon_config.h"
#include "daemon/frame_set_assembler.h"
#include "daemon/processing_graph.h"
#include "daemon/result_bus.h"
#include "daemon/rig_factory.h"
#include "daemon/session_recorder.h"
#include "daemon/trigger_scheduler.h"
#include "store/writer.h"

namespace handscan {

enum class SessionState { kIdle, kStarting, kRunning, kStopping, kFinished, kFailed };
const char* toString(SessionState s);

class SessionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// What is wrong with a session name (a folder under <storage>/sessions), or empty: 1..128
// letters, digits and . _ -, not starting with . _ or -. The daemon's headless --session and
// StartSession both hold to it.
std::string sessionNameProblem(const std::string& name);

struct SessionSpec {
  std::string name;                   // folder name under <storage>/sessions; must not exist yet
  uint64_t frames = 0;                // trigger count, 0: until stopped
  double rate_hz = 0;                 // 0: manual triggers only
  bool raw_frames = false;            // record every frame set's frames in the session store
  std::optional<store::Codec> codec;  // overrides the config's store.codec
  bool record = true;                 // false: no session folder (benches, rate tests)
  // Overrides of the configuration for this session.
  std::optional<std::vector<std::string>> stages;  // pipeline.stages
  std::optional<ProjectorMode> projector;          // projector.mode
  int projector_every = 0;                         // projector.every (kEveryNth), 0: the config's
  // Provenance, into the manifest: who started it, and free-form notes (subject, purpose).
  std::string started_by;
  std::map<std::string, std::string> metadata;
  double duration_s = 0;  // planned length, 0: none (the caller stops it)
};

// One live stage's time per frame set over the last sets it processed.
struct StageLatency {
  std::string stage;
  uint64_t count = 0;
  double p50_ms = 0, p99_ms = 0;
};

struct SessionCounts {
  uint64_t pulses = 0;
  uint64_t missed = 0;                 // trigger deadlines skipped (held past them), no set
  uint64_t complete = 0, partial = 0;  // what the assembler made of the triggers
  uint64_t empty = 0;                  // of the partial sets, those without any frame
  uint64_t skipped = 0;                // sets the live stages did not process (still recorded)
  uint64_t results = 0;
  // With frames recorded: sets the store recorded, and dropped (store_dropped by cause in the
  // store's stats).
  uint64_t recorded = 0, store_dropped = 0;

  uint64_t processed() const { return complete + partial - skipped; }
};

// Frame sets that were not taken or not recorded whole, for one cause.
struct SessionLoss {
  uint64_t sets = 0;
  std::string cause;  // a short name: trigger_missed, trigger_failed, partial, store_backlog...
  std::string why;    // a sentence for the operator, naming cameras and counters
};

// \context All public functions from one control thread, except state(), counts() and
// trigger(), which are thread-safe.
class Session {
 public:
  Session(const DaemonConfig& config, RigDevices* rig);
  ~Session();

  // Throws SessionError (naming the camera or file) and ends in Failed; nothing recorded is
  // lost.
  void start(const SessionSpec& spec);
  // Waits until the planned triggers have gone out, or the store failed (or `timeout_ms`); true
  // when the session should stop.
  bool waitTriggers(int64_t timeout_ms);
  void trigger();
  // Changes the trigger rate from the next pulse on (0: manual triggers only). Running only.
  void setRate(double hz);
  double rate() const { return rate_hz_.load(); }
  // Stops triggering, waits for the last frame sets, stops the cameras, finalises the
  // manifest. Idempotent.
  void stop();

  SessionState state() const { return state_.load(); }
  SessionCounts counts() const;
  // What kept frame sets from being taken or recorded whole, one entry per cause; empty when
  // every planned trigger's set is complete (and recorded, with frames recorded). A session
  // with any loss is incomplete: handscand exits 1, the service says incomplete.
  // \threadsafe
  std::vector<SessionLoss> losses() const;
  const std::filesystem::path& dir() const { return dir_; }
  const std::string& error() const { return error_; }
  const SessionSpec& spec() const { return spec_; }
  std::chrono::system_clock::time_point startedWall() const { return started_wall_; }
  // Seconds since the first pulse was armed (to the stop while stopped).
  double elapsedSeconds() const;
  std::vector<std::string> stageNames() const;
  // Camera `i`'s counters since this session started (the devices count from when they
  // opened). \threadsafe once started.
  CameraCounts cameraCounters(size_t i) const;
  size_t graphInFlight() const { return graph_ ? graph_->inFlight() : 0; }
  std::vector<StageLatency> stageLatency() const;
  // A copy of the newest frame of `camera` and its set's seq; false when the camera has sent
  // none yet or the session is not running. \threadsafe
  struct LatestFrame {
    std::vector<uint8_t> pixels;
    int width = 0, height = 0;
    PixelFormat format = PixelFormat::kBayerRG8;
    uint64_t seq = 0;
  };
  bool latestFrame(int camera, LatestFrame* out) const;
  // A recent frame set the one-shot stage decoded: `seq`, or the newest when 0; null when the
  // last few do not hold it. \threadsafe
  std::shared_ptr<const FrameSetResult> recentOneshot(uint64_t seq) const;
  // The store's figures; null when frames are not recorded.
  const store::SessionStore* store() const { return store_.get(); }
  ResultBus& bus() { return bus_; }
  // Results also go to `bus` (the daemon's, which outlives sessions). Before start(); a borrow
  // for the session's lifetime.
  void alsoPublishTo(ResultBus* bus) { daemon_bus_ = bus; }
  const FrameSetAssembler* assembler() const { return assembler_.get(); }
  const TriggerScheduler* scheduler() const { return scheduler_.get(); }
  nlohmann::json manifest() const;
  // Latency trigger → result, per frame set (ms), for benches.
  std::vector<double> latenciesMs() const;

 private:
  void onResult(FrameSetResult&& r);
  void fail(const std::string& why);
  void monitor();
  // Throws when the storage roots cannot hold the requested session (raw frames).
  void checkStorage() const;
  void openStore();
  nlohmann::json storeManifest() const;

  DaemonConfig config_;
  RigDevices* rig_;
  SessionSpec spec_;
  std::atomic<SessionState> state_{SessionState::kIdle};
  std::string error_;
  std::filesystem::path dir_;
  std::unique_ptr<FrameSetAssembler> assembler_;
  std::unique_ptr<ProcessingGraph> graph_;
  std::unique_ptr<store::SessionStore> store_;
  std::unique_ptr<BackgroundWorkers> background_;  // while frames are recorded
  uint64_t budget_sets_ = 0;  // sets the store's memory budget holds (camera pools grow by it)
  std::unique_ptr<SessionRecorder> recorder_;
  std::unique_ptr<TriggerScheduler> scheduler_;
  ResultBus bus_;
  ResultBus* daemon_bus_ = nullptr;
  std::atomic<uint64_t> complete_{0}, partial_{0}, skipped_{0}, results_{0}, empty_{0};
  uint64_t trigger_failed_at_start_ = 0;
  uint64_t logged_drops_ = 0;  // store drops already logged (monitor thread)
  mutable Mutex latency_mutex_;
  std::vector<double> latencies_ms_ ABSL_GUARDED_BY(latency_mutex_);
  std::vector<std::string> stage_names_;
  // Per stage, the last kStageWindow sets.
  std::vector<std::deque<float>> stage_ms_ ABSL_GUARDED_BY(latency_mutex_);
  std::deque<std::shared_ptr<const FrameSetResult>> recent_oneshot_ ABSL_GUARDED_BY(latency_mutex_);
  // The newest frame per camera, for previews: the assembler thread updates it when the lock is
  // free (never waits); readers copy a FrameRef out.
  mutable Mutex latest_mutex_;
  std::vector<FrameRef> latest_frames_ ABSL_GUARDED_BY(latest_mutex_);
  std::vector<uint64_t> latest_seq_ ABSL_GUARDED_BY(latest_mutex_);
  std::atomic<double> rate_hz_{0};
  bool stopped_ = false;  // stop() ran (control thread)
  // What stop() ends in, written into the manifest before state_ says it (control thread; the
  // monitor thread has ended by then).
  std::optional<SessionState> final_state_;
  std::vector<CameraCounters*> camera_counters_;
  std::vector<CameraCounts> counters_at_start_;
  std::chrono::system_clock::time_point started_wall_;
  int64_t started_ns_ = 0;
  std::atomic<int64_t> stopped_ns_{0};  // read by the monitor thread
  std::thread monitor_;
  std::atomic<bool> monitor_quit_{false};
};

}  // namespace handscan
