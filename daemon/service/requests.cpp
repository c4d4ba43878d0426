#include "daemon/service/requests.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <regex>
#include <set>

#include "core/printable.h"
#include "daemon/stages.h"

namespace handscan::service {
namespace {

constexpr int kMaxMetadataKeys = 64;
constexpr size_t kMaxMetadataBytes = 16384;

std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

// 0 (no timed triggers), or min_hz..1000 Hz.
bool isRateOrZero(double hz, double min_hz) {
  return std::isfinite(hz) && (hz == 0 || (hz >= min_hz && hz <= 1000));
}

// A planned length: 0 (none) up to a week.
void checkDuration(double s) {
  if (!std::isfinite(s) || s < 0 || s > 7 * 86400)
    invalid("duration_s", "must be 0..604800 s (got " + num(s) + ")");
}

}  // namespace

void invalid(const std::string& field, const std::string& what) {
  throw ServiceError(ErrorCode::kInvalidArgument, field + ": " + what);
}

v1::CameraRole roleOf(CameraRole r) {
  return r == CameraRole::kScanner ? v1::CAMERA_ROLE_SCANNER : v1::CAMERA_ROLE_MARKER;
}

SessionSpec sessionSpecOf(const v1::StartSessionRequest& q, const std::string& who) {
  if (const std::string why = sessionNameProblem(q.name()); !why.empty()) invalid("name", why);
  if (!isRateOrZero(q.rate_hz(), 0.01))
    invalid("rate_hz",
            "must be 0.01..1000 Hz, or 0 for manual triggers (got " + num(q.rate_hz()) + ")");
  if (q.rate_hz() == 0 && !q.manual_triggers())
    invalid("rate_hz", "0 needs manual_triggers (got 0 without it)");
  if (q.rate_hz() > 0 && q.manual_triggers())
    invalid("manual_triggers",
            "a session is either timed or manual (got rate_hz " + num(q.rate_hz()) + " too)");
  if (q.frames() > 1000000000ull)
    invalid("frames", "must be at most 1e9 (got " + std::to_string(q.frames()) + ")");
  checkDuration(q.duration_s());
  if (q.frames() > 0 && q.duration_s() > 0)
    invalid("duration_s", "give frames or duration_s, not both (got frames " +
                              std::to_string(q.frames()) + ", duration_s " + num(q.duration_s()) +
                              ")");
  if (q.transient() && q.record_frames())
    invalid("record_frames", "a transient session keeps nothing (got record_frames with it)");
  if (q.codec() != v1::CODEC_UNSPECIFIED && !q.record_frames())
    invalid("codec", "only with record_frames (got " + v1::Codec_Name(q.codec()) + ")");
  if (!v1::Codec_IsValid(q.codec()))
    invalid("codec", "unknown (got " + std::to_string(q.codec()) + ")");
  std::set<std::string> seen;
  for (int i = 0; i < q.stages_size(); ++i) {
    const std::string& st = q.stages(i);
    const std::string f = "stages[" + std::to_string(i) + "]";
    if (!findStage(st))
      invalid(f, "unknown stage '" + printable(st, 64) + "' (known: " + stageNameList() + ")");
    if (!seen.insert(st).second) invalid(f, "'" + st + "' twice");
  }
  if (!v1::ProjectorMode_IsValid(q.projector()))
    invalid("projector", "unknown mode (got " + std::to_string(q.projector()) + ")");
  if (q.projector() == v1::PROJECTOR_MODE_EVERY_NTH && q.projector_every() < 1)
    invalid("projector_every", "must be >= 1 with PROJECTOR_MODE_EVERY_NTH (got " +
                                   std::to_string(q.projector_every()) + ")");
  if (q.projector() != v1::PROJECTOR_MODE_EVERY_NTH && q.projector_every() != 0)
    invalid("projector_every",
            "only with PROJECTOR_MODE_EVERY_NTH (got " + std::to_string(q.projector_every()) + ")");
  // Bounded as a whole: every session's metadata travels in ListSessions, whose reply must stay
  // far below a default client's 4 MB.
  static const std::regex key_re("[A-Za-z0-9_.-]{1,64}");
  if (q.metadata_size() > kMaxMetadataKeys)
    invalid("metadata", "at most " + std::to_string(kMaxMetadataKeys) + " keys (got " +
                            std::to_string(q.metadata_size()) + ")");
  size_t metadata_bytes = 0;
  for (const auto& [k, v] : q.metadata()) {
    if (!std::regex_match(k, key_re))
      invalid("metadata", "keys: letters, digits and _ . - (1..64) (got '" + printable(k) + "')");
    if (v.size() > 4096)
      invalid("metadata[" + k + "]", "at most 4096 bytes (got " + std::to_string(v.size()) + ")");
    for (const char ch : v)
      if ((static_cast<unsigned char>(ch) < 0x20 && ch != '\t' && ch != '\n') || ch == 0x7f)
        invalid("metadata[" + k + "]",
                "control characters other than tab and newline are not "
                "kept (got '" +
                    printable(v) + "')");
    metadata_bytes += k.size() + v.size();
  }
  if (metadata_bytes > kMaxMetadataBytes)
    invalid("metadata", "at most " + std::to_string(kMaxMetadataBytes) + " bytes in all (got " +
                            std::to_string(metadata_bytes) + ")");

  SessionSpec spec;
  spec.name = q.name();
  spec.frames = q.frames();
  spec.rate_hz = q.rate_hz();
  spec.duration_s = q.duration_s();
  // A timed session of a duration is that many triggers (exact, whatever the first pulse's arming
  // takes); a manual one ends when the time is up.
  if (q.duration_s() > 0 && q.rate_hz() > 0)
    spec.frames =
        std::max<uint64_t>(1, static_cast<uint64_t>(std::llround(q.rate_hz() * q.duration_s())));
  spec.raw_frames = q.record_frames();
  spec.record = !q.transient();
  if (q.codec() == v1::CODEC_RAW) spec.codec = store::Codec::kRaw;
  if (q.codec() == v1::CODEC_LZ4) spec.codec = store::Codec::kLz4;
  if (q.stages_size() > 0)
    spec.stages = std::vector<std::string>(q.stages().begin(), q.stages().end());
  switch (q.projector()) {
    case v1::PROJECTOR_MODE_OFF:
      spec.projector = ProjectorMode::kOff;
      break;
    case v1::PROJECTOR_MODE_ALWAYS:
      spec.projector = ProjectorMode::kAlways;
      break;
    case v1::PROJECTOR_MODE_STROBED:
      spec.projector = ProjectorMode::kStrobed;
      break;
    case v1::PROJECTOR_MODE_EVERY_NTH:
      spec.projector = ProjectorMode::kEveryNth;
      spec.projector_every = q.projector_every();
      break;
    default:
      break;
  }
  spec.started_by = who;
  spec.metadata = {q.metadata().begin(), q.metadata().end()};
  return spec;
}

uint32_t triggerCountOf(const v1::TriggerRequest& q) {
  if (q.count() > 100)
    invalid("count", "at most 100 pulses per call (got " + std::to_string(q.count()) + ")");
  return std::max<uint32_t>(1, q.count());
}

void checkTriggerRate(double rate_hz) {
  if (!isRateOrZero(rate_hz, 0.01))
    invalid("rate_hz",
            "must be 0.01..1000 Hz, or 0 for manual triggers only (got " + num(rate_hz) + ")");
}

int cameraIndexOf(const std::vector<std::string>& names, const std::string& name,
                  const std::string& field) {
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i);
  size_t i = 0;
  const auto [end, ec] = std::from_chars(name.data(), name.data() + name.size(), i);
  if (!name.empty() && ec == std::errc() && end == name.data() + name.size() && i < names.size())
    return static_cast<int>(i);
  invalid(field, "no camera '" + printable(name, 64) + "' in the rig (" +
                     std::to_string(names.size()) +
                     " cameras: " + (names.empty() ? "" : names.front()) + " … " +
                     (names.empty() ? "" : names.back()) + ")");
}

CameraConfig CameraSettingsChange::apply(const CameraConfig& current) const {
  CameraConfig cc = current;
  if (request.has_exposure_us()) cc.exposure_us = request.exposure_us();
  if (request.has_gain_db()) cc.gain_db = request.gain_db();
  if (request.has_white_balance_red()) cc.white_balance_red = request.white_balance_red();
  if (request.has_white_balance_blue()) cc.white_balance_blue = request.white_balance_blue();
  return cc;
}

CameraSettingsChange cameraSettingsOf(const v1::SetCameraSettingsRequest& q,
                                      const std::vector<CameraEntry>& cameras) {
  std::vector<std::string> names;
  for (const auto& e : cameras)
    names.push_back(e.config.name);
  if (q.has_exposure_us() &&
      !(std::isfinite(q.exposure_us()) && q.exposure_us() >= 10 && q.exposure_us() <= 1e6))
    invalid("exposure_us", "must be 10..1000000 µs (got " + num(q.exposure_us()) + ")");
  if (q.has_gain_db() && !(std::isfinite(q.gain_db()) && q.gain_db() >= 0 && q.gain_db() <= 48))
    invalid("gain_db", "must be 0..48 dB (got " + num(q.gain_db()) + ")");
  if (q.has_white_balance_red() && !(q.white_balance_red() >= 0.1 && q.white_balance_red() <= 10))
    invalid("white_balance_red", "must be 0.1..10 (got " + num(q.white_balance_red()) + ")");
  if (q.has_white_balance_blue() &&
      !(q.white_balance_blue() >= 0.1 && q.white_balance_blue() <= 10))
    invalid("white_balance_blue", "must be 0.1..10 (got " + num(q.white_balance_blue()) + ")");
  if (!q.has_exposure_us() && !q.has_gain_db() && !q.has_white_balance_red() &&
      !q.has_white_balance_blue())
    invalid("exposure_us", "nothing to set (give exposure_us, gain_db or a white balance)");
  if (!v1::CameraRole_IsValid(q.role()))
    invalid("role", "unknown (got " + std::to_string(q.role()) + ")");
  if (q.role() != v1::CAMERA_ROLE_UNSPECIFIED && q.cameras_size() > 0)
    invalid("cameras", "give a role or a list of cameras, not both");
  std::vector<int> which;
  for (int i = 0; i < q.cameras_size(); ++i) {
    const int c = cameraIndexOf(names, q.cameras(i), "cameras[" + std::to_string(i) + "]");
    if (std::find(which.begin(), which.end(), c) == which.end()) which.push_back(c);
  }
  if (q.cameras_size() == 0)
    for (size_t i = 0; i < cameras.size(); ++i)
      if (q.role() == v1::CAMERA_ROLE_UNSPECIFIED || roleOf(cameras[i].role) == q.role())
        which.push_back(static_cast<int>(i));
  return {which, q};
}

PreflightOptions preflightOf(const v1::CheckRequest& q) {
  if (!isRateOrZero(q.rate_hz(), 1))
    invalid("rate_hz", "must be 1..1000 Hz, or 0 for 30 (got " + num(q.rate_hz()) + ")");
  if (q.triggers() > 100)
    invalid("triggers", "at most 100 (got " + std::to_string(q.triggers()) + ")");
  const double rate = q.rate_hz() > 0 ? q.rate_hz() : 30;
  if ((q.triggers() ? q.triggers() : 5) / rate > 30)
    invalid("triggers", "the self-test must fit in 30 s (got " + std::to_string(q.triggers()) +
                            " at " + num(rate) + " Hz)");
  checkDuration(q.duration_s());
  PreflightOptions o;
  o.rate_hz = rate;
  o.triggers = q.triggers() > 0 ? q.triggers() : 5;
  o.record_frames = q.record_frames();
  o.duration_s = q.duration_s() > 0 ? q.duration_s() : 60;
  return o;
}

int previewQualityOf(const v1::GetPreviewRequest& q) {
  if (q.quality() < 0 || q.quality() > 100)
    invalid("quality", "must be 1..100, or 0 for 85 (got " + std::to_string(q.quality()) + ")");
  // Below 16 px a preview shows nothing, and OpenCV refuses to scale a Bayer image so far.
  if (q.max_width() != 0 && (q.max_width() < 16 || q.max_width() > 16384))
    invalid("max_width", "must be 16..16384 px, or 0 for the full width (got " +
                             std::to_string(q.max_width()) + ")");
  return q.quality() ? q.quality() : 85;
}

}  // namespace handscan::service
