#include "daemon/service/status_parts.h"

#include <google/protobuf/descriptor.h>
#include <sys/statvfs.h>

#include <chrono>
#include <ctime>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/printable.h"
#include "store/manifest.h"
#include "store/record.h"

namespace handscan::service {
namespace fs = std::filesystem;

namespace {

v1::SessionState sessionStateOf(const std::string& s) {
  switch (store::parseManifestState(s)) {
    case store::ManifestState::kStarting:
      return v1::SESSION_STATE_STARTING;
    case store::ManifestState::kRunning:
      return v1::SESSION_STATE_RUNNING;
    case store::ManifestState::kStopping:
      return v1::SESSION_STATE_STOPPING;
    case store::ManifestState::kFinished:
      return v1::SESSION_STATE_FINISHED;
    case store::ManifestState::kFailed:
      return v1::SESSION_STATE_FAILED;
    case store::ManifestState::kInterrupted:
      return v1::SESSION_STATE_INTERRUPTED;
    case store::ManifestState::kUnknown:
      break;
  }
  return v1::SESSION_STATE_UNSPECIFIED;
}

v1::Codec codecOf(store::Codec c) {
  return c == store::Codec::kLz4 ? v1::CODEC_LZ4 : v1::CODEC_RAW;
}

}  // namespace

v1::CameraState cameraStateOf(CameraState s) {
  switch (s) {
    case CameraState::kClosed:
      return v1::CAMERA_STATE_CLOSED;
    case CameraState::kOpen:
      return v1::CAMERA_STATE_OPEN;
    case CameraState::kStreaming:
      return v1::CAMERA_STATE_STREAMING;
    case CameraState::kLost:
      return v1::CAMERA_STATE_LOST;
  }
  return v1::CAMERA_STATE_UNSPECIFIED;
}

std::optional<v1::SessionInfo> sessionInfoInFolder(const fs::path& dir) {
  try {
    const auto m = store::SessionManifest::read(dir);
    if (!m) return std::nullopt;
    return sessionInfoOf(m->json(), dir);
  } catch (const std::exception& e) {
    v1::SessionInfo i;
    i.set_name(dir.filename().string());
    i.set_path(dir.string());
    i.set_state(v1::SESSION_STATE_UNSPECIFIED);
    i.set_error((dir / store::kManifestFile).string() +
                ": unreadable: " + printable(e.what(), 200));
    return i;
  }
}

v1::SessionInfo sessionInfoOf(const nlohmann::json& m, const fs::path& dir) {
  v1::SessionInfo i;
  i.set_name(m.value("name", dir.filename().string()));
  i.set_state(sessionStateOf(m.value("state", "")));
  i.set_error(m.value("error", ""));
  i.set_path(dir.string());
  i.set_started_by(m.value("started_by", ""));
  std::tm tm{};
  const std::string utc = m.value("started_utc", "");
  if (strptime(utc.c_str(), "%Y-%m-%dT%H:%M:%SZ", &tm))
    i.set_started_unix_ns(static_cast<int64_t>(timegm(&tm)) * 1000000000);
  const int64_t t0 = m.value("started_host_ns", int64_t{0}),
                t1 = m.value("stopped_host_ns", int64_t{0});
  if (t0 && t1) i.set_duration_s((t1 - t0) / 1e9);
  if (m.contains("spec")) {
    const auto& sp = m["spec"];
    i.set_rate_hz(sp.value("rate_hz", 0.0));
    i.set_frames(sp.value("frames", uint64_t{0}));
    i.set_raw_frames(sp.value("raw_frames", false));
    store::Codec codec = store::Codec::kRaw;  // a codec it does not know reads as raw
    store::parseCodec(sp.value("codec", "raw"), &codec);
    i.set_codec(codecOf(codec));
  }
  if (m.contains("stages") && m["stages"].is_array())
    for (const auto& s : m["stages"])
      if (s.is_string()) i.add_stages(s.get<std::string>());
  if (m.contains("metadata") && m["metadata"].is_object())
    for (const auto& [k, v] : m["metadata"].items())
      if (v.is_string()) (*i.mutable_metadata())[k] = v.get<std::string>();
  if (m.contains("trigger")) i.set_triggers(m["trigger"].value("pulses", uint64_t{0}));
  if (m.contains("frame_sets")) {
    const auto& fs_ = m["frame_sets"];
    i.set_complete(fs_.value("complete", uint64_t{0}));
    i.set_partial(fs_.value("partial", uint64_t{0}));
    i.set_processed(fs_.value("processed", uint64_t{0}));
    i.set_skipped(fs_.value("skipped_by_stages", uint64_t{0}));
  }
  if (m.contains("store")) {
    i.set_recorded(m["store"].value("sets_recorded", uint64_t{0}));
    i.set_store_dropped(m["store"].value("sets_dropped", uint64_t{0}));
  }
  if (m.contains("incomplete") && m["incomplete"].is_boolean()) {
    i.set_incomplete(m["incomplete"].get<bool>());
    if (m.contains("losses") && m["losses"].is_array())
      for (const auto& l : m["losses"])
        if (l.is_object() && l.contains("why") && l["why"].is_string())
          i.add_losses(l["why"].get<std::string>());
  } else {  // a manifest from before the losses were written
    i.set_incomplete(i.raw_frames() && i.recorded() != i.triggers());
  }
  if (m.contains("trigger") && m["trigger"].is_object())
    i.set_missed_deadlines(m["trigger"].value("missed_deadlines", uint64_t{0}));
  return i;
}

double freeGb(const fs::path& p) {
  fs::path at = p;
  while (!fs::exists(at) && at.has_parent_path() && at != at.parent_path())
    at = at.parent_path();
  struct statvfs v {};
  if (::statvfs(at.c_str(), &v) != 0) return -1;
  return static_cast<double>(v.f_bavail) * v.f_frsize / 1e9;
}

v1::SessionInfo sessionInfoOf(const Session& s, store::Codec codec) {
  v1::SessionInfo i;
  const SessionSpec& sp = s.spec();
  i.set_name(sp.name);
  const SessionState st = s.state();
  i.set_state(sessionStateOf(toString(st)));
  if (st == SessionState::kFinished || st == SessionState::kFailed) i.set_error(s.error());
  i.set_path(s.dir().string());
  i.set_started_by(sp.started_by);
  i.set_started_unix_ns(
      std::chrono::duration_cast<std::chrono::nanoseconds>(s.startedWall().time_since_epoch())
          .count());
  i.set_duration_s(s.elapsedSeconds());
  i.set_rate_hz(s.rate());
  i.set_frames(sp.frames);
  i.set_raw_frames(sp.raw_frames);
  i.set_codec(codecOf(sp.codec.value_or(codec)));
  for (const auto& n : s.stageNames())
    i.add_stages(n);
  for (const auto& [k, v] : sp.metadata)
    (*i.mutable_metadata())[k] = v;
  const SessionCounts c = s.counts();
  i.set_triggers(c.pulses);
  i.set_complete(c.complete);
  i.set_partial(c.partial);
  i.set_processed(c.processed());
  i.set_skipped(c.skipped);
  i.set_recorded(c.recorded);
  i.set_store_dropped(c.store_dropped);
  i.set_missed_deadlines(c.missed);
  if (st == SessionState::kFinished || st == SessionState::kFailed) {
    const auto losses = s.losses();
    i.set_incomplete(!losses.empty());
    for (const auto& l : losses)
      i.add_losses(l.why);
  }
  return i;
}

void setCounters(const CameraCounts& k, v1::CameraStatus* out) {
  // Each counter by its name: a counter added to the table reaches Status once the message
  // has a field of that name (status_parts_test checks that every one has).
  static const auto fields = [] {
    std::vector<const google::protobuf::FieldDescriptor*> f;
    for (const auto& c : kCameraCounterFields)
      f.push_back(v1::CameraStatus::descriptor()->FindFieldByName(c.name));
    return f;
  }();
  const auto* reflection = out->GetReflection();
  for (size_t i = 0; i < fields.size(); ++i)
    if (fields[i] && fields[i]->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_UINT64)
      reflection->SetUInt64(out, fields[i], k.*kCameraCounterFields[i].count);
}

void setLateness(const LatenessStats& l, v1::Lateness* out) {
  out->set_count(l.count);
  out->set_p50_us(l.p50_us);
  out->set_p99_us(l.p99_us);
  out->set_max_us(l.max_us);
}

void setStoreStats(const store::StoreStats& k, bool recording, v1::StoreStatus* so) {
  so->set_recording(recording);
  so->set_recorded(k.recorded);
  so->set_backlog_sets(k.queued_sets);
  so->set_backlog_mb(k.held_bytes / 1e6);
  so->set_backlog_peak_mb(k.held_peak_bytes / 1e6);
  so->set_mb_per_s(k.seconds > 0 ? k.disk_bytes / 1e6 / k.seconds : 0);
  so->set_compression(k.payload_bytes ? static_cast<double>(k.raw_bytes) / k.payload_bytes : 1);
  so->set_failure(k.failure);
}

}  // namespace handscan::service
