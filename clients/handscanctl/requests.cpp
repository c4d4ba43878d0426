#include "clients/handscanctl/requests.h"

#include <algorithm>
#include <set>
#include <stdexcept>

namespace handscan::ctl {
namespace {

bool parseNumber(const std::string& s, double* v) {
  try {
    size_t used = 0;
    *v = std::stod(s, &used);
    return used == s.size() && std::isfinite(*v);
  } catch (const std::exception&) {
    return false;
  }
}

bool validKey(const std::string& k) {
  if (k.empty()) return false;
  for (char c : k)
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
          c == '-' || c == '.'))
      return false;
  return true;
}

}  // namespace

CLI::Validator nonNegative() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        double v = 0;
        return parseNumber(s, &v) && v >= 0 ? "" : "expected a number >= 0 (got '" + s + "')";
      },
      ">= 0");
}

CLI::Validator finite() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        double v = 0;
        return parseNumber(s, &v) ? "" : "expected a number (got '" + s + "')";
      },
      "number");
}

void parseProjector(const std::string& text, v1::StartSessionRequest* req) {
  if (text.empty()) return;
  if (text == "off") {
    req->set_projector(v1::PROJECTOR_MODE_OFF);
  } else if (text == "always") {
    req->set_projector(v1::PROJECTOR_MODE_ALWAYS);
  } else if (text == "strobed") {
    req->set_projector(v1::PROJECTOR_MODE_STROBED);
  } else if (text.rfind("every:", 0) == 0) {
    const std::string n = text.substr(6);
    const bool digits =
        !n.empty() && n.size() <= 6 && n.find_first_not_of("0123456789") == std::string::npos;
    if (!digits || std::stoi(n) < 1)
      throw std::invalid_argument("--projector: expected every:N with a whole N >= 1 (got '" +
                                  text + "')");
    req->set_projector(v1::PROJECTOR_MODE_EVERY_NTH);
    req->set_projector_every(std::stoi(n));
  } else {
    throw std::invalid_argument("--projector: expected off, always, strobed or every:N (got '" +
                                text + "')");
  }
}

v1::StartSessionRequest startSessionRequest(const SessionStartArgs& a) {
  v1::StartSessionRequest req;
  if (a.name.empty()) throw std::invalid_argument("--name: expected the session's name");
  req.set_name(a.name);
  const bool rate = !std::isnan(a.rate_hz);
  if (rate == a.manual)
    throw std::invalid_argument(rate ? "--rate: not with --manual (triggers only by `trigger`)"
                                     : "--rate: expected a trigger rate (--rate HZ) or --manual");
  if (rate) req.set_rate_hz(a.rate_hz);
  req.set_manual_triggers(a.manual);
  if (a.frames > 0 && a.duration_s > 0)
    throw std::invalid_argument("--frames: not with --duration (the session stops at one of them)");
  req.set_frames(a.frames);
  req.set_duration_s(a.duration_s);
  req.set_record_frames(a.raw);
  if (!a.codec.empty()) {
    if (!a.raw)
      throw std::invalid_argument("--codec: only with --raw (got --codec " + a.codec +
                                  " without recorded frames)");
    if (a.codec == "raw")
      req.set_codec(v1::CODEC_RAW);
    else if (a.codec == "lz4")
      req.set_codec(v1::CODEC_LZ4);
    else
      throw std::invalid_argument("--codec: expected raw or lz4 (got '" + a.codec + "')");
  }
  for (const auto& s : a.stages)
    if (!s.empty()) req.add_stages(s);
  parseProjector(a.projector, &req);
  auto& md = *req.mutable_metadata();
  for (const auto& kv : a.meta) {
    const auto eq = kv.find('=');
    const std::string key = kv.substr(0, eq);
    if (eq == std::string::npos || !validKey(key))
      throw std::invalid_argument(
          "--meta: expected KEY=VALUE, KEY of letters, digits, _ - . (got '" + kv + "')");
    if (md.count(key))
      throw std::invalid_argument("--meta: " + key + " given twice (got '" + kv + "')");
    md[key] = kv.substr(eq + 1);
  }
  for (const auto& [key, value] :
       {std::pair<std::string, const std::string*>{"purpose", &a.purpose},
        {"subject", &a.subject},
        {"notes", &a.notes}}) {
    if (value->empty()) continue;
    if (md.count(key))
      throw std::invalid_argument("--" + key + ": given also as --meta " + key + "=" + md[key]);
    md[key] = *value;
  }
  return req;
}

v1::SetCameraSettingsRequest settingsRequest(const SettingsArgs& a) {
  v1::SetCameraSettingsRequest req;
  if (std::isnan(a.exposure_us) && std::isnan(a.gain_db) && std::isnan(a.wb_red) &&
      std::isnan(a.wb_blue))
    throw std::invalid_argument(
        "settings set: expected at least one of --exposure, --gain, --wb-red, --wb-blue");
  if (!std::isnan(a.exposure_us)) {
    if (!(a.exposure_us > 0))
      throw std::invalid_argument("--exposure: expected microseconds > 0 (got " +
                                  std::to_string(a.exposure_us) + ")");
    req.set_exposure_us(a.exposure_us);
  }
  if (!std::isnan(a.gain_db)) req.set_gain_db(a.gain_db);
  for (const auto& [opt, v, set] :
       {std::tuple{"--wb-red", a.wb_red, &v1::SetCameraSettingsRequest::set_white_balance_red},
        std::tuple{"--wb-blue", a.wb_blue,
                   &v1::SetCameraSettingsRequest::set_white_balance_blue}}) {
    if (std::isnan(v)) continue;
    if (!(v > 0))
      throw std::invalid_argument(std::string(opt) + ": expected a ratio to green > 0 (got " +
                                  std::to_string(v) + ")");
    (req.*set)(v);
  }
  if (a.role == "marker")
    req.set_role(v1::CAMERA_ROLE_MARKER);
  else if (a.role == "scanner")
    req.set_role(v1::CAMERA_ROLE_SCANNER);
  else if (!a.role.empty())
    throw std::invalid_argument("--role: expected marker or scanner (got '" + a.role + "')");
  std::set<std::string> seen;
  for (const auto& c : a.cameras) {
    if (c.empty()) continue;
    if (!seen.insert(c).second) throw std::invalid_argument("--cameras: " + c + " given twice");
    req.add_cameras(c);
  }
  return req;
}

std::vector<v1::Component> parseComponents(const std::vector<std::string>& names) {
  std::vector<v1::Component> out;
  for (const auto& n : names) {
    v1::Component c;
    if (n == "markers")
      c = v1::COMPONENT_MARKERS;
    else if (n == "segments")
      c = v1::COMPONENT_SEGMENTS;
    else if (n == "oneshot")
      c = v1::COMPONENT_ONESHOT;
    else if (n == "cameras")
      c = v1::COMPONENT_CAMERAS;
    else
      throw std::invalid_argument(
          "--components: expected markers, segments, oneshot or cameras (got '" + n + "')");
    if (std::find(out.begin(), out.end(), c) == out.end()) out.push_back(c);
  }
  return out;
}

}  // namespace handscan::ctl
