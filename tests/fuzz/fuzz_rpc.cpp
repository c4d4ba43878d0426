// The control service's requests (handscan.v1) as a client may send them: the input's first byte
// picks the request type, the rest is that protobuf, given to a RigController built once on two
// synthetic sim cameras (64×48, no clip, no realtime scheduling, no arming wait). ServiceError
// is the expected refusal; one of kInvalidArgument must change nothing the rig reports.
//
//   0 StartSessionRequest      a session that starts is stopped at once and its folder removed
//   1 TriggerRequest           on a running manual session ("live", transient)
//   2 SetTriggerRateRequest    on the live session, its rate set back to 0 afterwards
//   3 SetCameraSettingsRequest between sessions; what it set is put back afterwards
//   4 GetPreviewRequest        on the live session, which has had a frame
//   5 GetSessionRequest
//   6 WatchResultsRequest      the gRPC reactor's checks, then a subscription to the results
#include <google/protobuf/stubs/logging.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <deque>
#include <thread>

#include "daemon/rig_factory.h"
#include "daemon/service/rig_controller.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

namespace fs = std::filesystem;
using namespace handscan;
using service::ErrorCode;
using service::RigController;
using service::ServiceError;

constexpr const char* kWho = "fuzz";
RigController* rig = nullptr;  // never destroyed: libFuzzer may exit from any thread
DaemonConfig config;
bool live = false;
// The inputs before this one: the controller keeps state from input to input, so a finding may
// need them. Written out (rpc-history-N.bin, oldest first) when the harness's own calls fail.
std::deque<std::string> history;

void saveHistory() {
  for (size_t i = 0; i < history.size(); ++i)
    fuzz::writeFile("rpc-history-" + std::to_string(i) + ".bin", history[i]);
}

fs::path storage() {
  return fuzz::scratch() / "storage";
}

// The harness's own calls: valid requests that must go through.
template <typename F>
void must(const char* what, F&& call) {
  try {
    call();
  } catch (const ServiceError& e) {
    saveHistory();
    fuzz::finding(what, e.what());
  }
}

void startLive() {
  if (live) return;
  v1::StartSessionRequest q;
  q.set_name("live");
  q.set_manual_triggers(true);
  q.set_transient(true);
  must("starting the live session", [&] { rig->startSession(kWho, q); });
  live = true;
  // A frame for the previews: a pulse every 100 ms until camera 0 has shown one (with no arming
  // time, arm_ms 0, the first may reach a camera before it streams).
  v1::GetPreviewRequest p;
  p.set_camera("0");
  p.set_max_width(16);
  for (int i = 0; i < 3000; ++i) {
    if (i % 100 == 0)
      must("a trigger of the live session", [&] { rig->trigger(kWho, v1::TriggerRequest{}); });
    try {
      rig->preview(p);
      return;
    } catch (const ServiceError&) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  saveHistory();
  fuzz::finding("live session", "no preview within 3 s of 30 triggers");
}

void stopLive() {
  if (!live) return;
  live = false;
  must("stopping the live session", [&] { rig->stopSession(kWho); });
}

void stopStarted(const std::string& name) {
  try {
    rig->stopSession(kWho);
  } catch (const ServiceError&) {
    // It ended by itself (its frames were out) before the stop.
  }
  // Wait for an ending the housekeeping thread began, then leave nothing for the next input.
  for (int i = 0; i < 5000 && rig->sessionRunning(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  std::error_code ec;
  if (!name.empty()) fs::remove_all(storage() / "sessions" / name, ec);
}

// What the rig reports of itself but the cameras' momentary states.
std::string rigState() {
  v1::Rig r = rig->rig();
  for (auto& c : *r.mutable_cameras())
    c.clear_state();
  return r.SerializeAsString();
}

// The call itself: a refusal for a bad argument leaves the rig as it was.
template <typename F>
void refusedChangesNothing(F&& call) {
  const std::string before = rigState();
  try {
    call();
  } catch (const ServiceError& e) {
    if (e.code() == ErrorCode::kInvalidArgument && rigState() != before)
      fuzz::finding("a refused request", std::string("changed the rig: ") + e.what());
    throw;
  }
}

template <typename Request>
bool parse(Request* q, const uint8_t* data, size_t size) {
  return q->ParseFromArray(data, static_cast<int>(size));
}

void watch(const v1::WatchResultsRequest& q) {
  // grpc_service.cpp's WatchResults checks these before it subscribes.
  for (int i = 0; i < q.components_size(); ++i)
    if (!v1::Component_IsValid(q.components(i)) || q.components(i) == v1::COMPONENT_UNSPECIFIED)
      throw ServiceError(ErrorCode::kInvalidArgument, "components: unknown");
  if (q.queue() > 4096) throw ServiceError(ErrorCode::kInvalidArgument, "queue: at most 4096");
  auto sub = rig->results().subscribe(q.queue() ? q.queue() : 256);
  rig->results().unsubscribe(sub);
}

void request(uint8_t kind, const uint8_t* data, size_t size) {
  switch (kind % 7) {
    case 0: {
      v1::StartSessionRequest q;
      if (!parse(&q, data, size)) return;
      stopLive();
      refusedChangesNothing([&] { rig->startSession(kWho, q); });
      stopStarted(q.name());
      return;
    }
    case 1: {
      v1::TriggerRequest q;
      if (!parse(&q, data, size)) return;
      startLive();
      refusedChangesNothing([&] { rig->trigger(kWho, q); });
      return;
    }
    case 2: {
      v1::SetTriggerRateRequest q;
      if (!parse(&q, data, size)) return;
      startLive();
      // Manual again afterwards, refused or not: no load left for the next input.
      struct Manual {
        ~Manual() {
          must("the live session's rate back to 0",
               [] { rig->setTriggerRate(kWho, v1::SetTriggerRateRequest{}); });
        }
      } manual;
      refusedChangesNothing([&] { rig->setTriggerRate(kWho, q); });
      return;
    }
    case 3: {
      v1::SetCameraSettingsRequest q;
      if (!parse(&q, data, size)) return;
      stopLive();
      refusedChangesNothing([&] { rig->setCameraSettings(kWho, q); });
      // The start-up settings again, so that no input slows the next (a 1 s exposure would).
      for (size_t c = 0; c < config.cameras.size(); ++c) {
        const CameraConfig& cc = config.cameras[c].config;
        v1::SetCameraSettingsRequest back;
        back.add_cameras(cc.name);
        back.set_exposure_us(cc.exposure_us);
        back.set_gain_db(cc.gain_db);
        back.set_white_balance_red(cc.white_balance_red);
        back.set_white_balance_blue(cc.white_balance_blue);
        must("the start-up settings again", [&] { rig->setCameraSettings(kWho, back); });
      }
      return;
    }
    case 4: {
      v1::GetPreviewRequest q;
      if (!parse(&q, data, size)) return;
      startLive();
      v1::Preview p;
      refusedChangesNothing([&] { p = rig->preview(q); });
      if (p.jpeg().empty()) fuzz::finding("preview", "an empty JPEG");
      return;
    }
    case 5: {
      v1::GetSessionRequest q;
      if (!parse(&q, data, size)) return;
      refusedChangesNothing([&] { rig->session(q.name()); });
      return;
    }
    case 6: {
      v1::WatchResultsRequest q;
      if (!parse(&q, data, size)) return;
      refusedChangesNothing([&] { watch(q); });
      return;
    }
  }
}

}  // namespace

// No LeakSanitizer here: sessions run across inputs with frame sets in flight and TBB keeps
// its queues and scheduler observers in tbbmalloc's pools, which LeakSanitizer does not scan, so
// libFuzzer's check after an input (and the one at exit) would report them as leaks. The
// sessions' own teardown is checked by the daemon and store tests under `make asan`.
extern "C" const char* __asan_default_options() {
  return "detect_leaks=0";
}

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);  // invalid UTF-8 in a string field: no parse, no log
  spdlog::set_level(spdlog::level::warn);    // a started session is no news here
  config.source = "fuzz";
  config.storage_root = storage();
  config.sim_width = 64;
  config.sim_height = 48;
  config.sim_link = SimLink::kNone;
  config.sim_readout_us = 100;
  config.realtime = false;
  config.arm_ms = 0;
  config.threads = 1;
  config.ring_capacity = 16;
  config.stages = {"frame-stats"};
  config.store_direct_io = false;
  config.store_segment_mb = 16;
  config.store_budget_mb = 16;
  config.store_sync_ms = 0;
  for (int c = 0; c < 2; ++c) {
    CameraEntry e;
    e.driver = "sim";
    e.role = c == 0 ? CameraRole::kScanner : CameraRole::kMarker;
    e.config.name = "cam_0" + std::to_string(c);
    e.config.id = "SIM-" + e.config.name;
    e.config.width = 64;
    e.config.height = 48;
    e.config.exposure_us = 100;
    e.config.buffers = 8;
    config.cameras.push_back(e);
  }
  fs::create_directories(storage());
  DaemonConfig built = config;
  auto devices = buildRig(built);
  rig = new RigController(built, std::move(devices));
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  fuzz::expectOnly<ServiceError>("", [&] { request(data[0], data + 1, size - 1); });
  history.emplace_back(reinterpret_cast<const char*>(data), size);
  if (history.size() > 8) history.pop_front();
  return 0;
}
