#include "daemon/daemon_config.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <type_traits>

#include "daemon/stages.h"

namespace handscan {
namespace fs = std::filesystem;
namespace {

// A number as the messages show it: 1e+12, 0.5, -3 (not std::to_string's six decimals).
std::string show(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}
  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw ConfigError(file_ + ": " + key + ": " + what);
  }
  template <typename T>
  T get(const YAML::Node& n, const std::string& key, const std::string& field, T fallback) const {
    const YAML::Node v = n[key];
    if (!v) return fallback;
    try {
      return v.as<T>();
    } catch (const YAML::Exception&) {
      fail(field,
           "wrong type (got '" + (v.IsScalar() ? v.Scalar() : std::string("a map or list")) + "')");
    }
  }
  // A number within [lo, hi] (finite): "must be LO..HI UNIT (got V)".
  template <typename T>
  T number(const YAML::Node& n, const std::string& key, const std::string& field, T fallback, T lo,
           T hi, const char* unit = "") const {
    const YAML::Node v = n[key];
    if (!v) return fallback;
    double d = 0;
    try {
      d = v.as<double>();
    } catch (const YAML::Exception&) {
      fail(field,
           "wrong type (got '" + (v.IsScalar() ? v.Scalar() : std::string("a map or list")) + "')");
    }
    const std::string range = show(static_cast<double>(lo)) + ".." + show(static_cast<double>(hi)) +
                              (*unit ? " " : "") + unit;
    if (!std::isfinite(d) || d < static_cast<double>(lo) || d > static_cast<double>(hi))
      fail(field, "must be " + range + " (got " + v.Scalar() + ")");
    if constexpr (std::is_integral_v<T>) {
      if (d != std::floor(d))
        fail(field, "must be a whole number, " + range + " (got " + v.Scalar() + ")");
    }
    return static_cast<T>(d);
  }
  void known(const YAML::Node& n, const std::string& prefix,
             const std::set<std::string>& keys) const {
    if (!n || !n.IsMap()) return;
    for (const auto& kv : n) {
      const std::string k = kv.first.Scalar();
      if (!keys.count(k)) fail(prefix + k, "unknown key");
    }
  }
  // Every map of the document: keys are names, each once. yaml-cpp keeps duplicates and reads
  // the first, so a second `exposure_us:` further down would be ignored silently.
  void keysUnique(const YAML::Node& n, const std::string& path) const {
    if (n.IsMap()) {
      std::map<std::string, int> seen;  // key → line
      for (const auto& kv : n) {
        const std::string at = path.empty() ? "" : path + ".";
        if (!kv.first.IsScalar())
          fail(path.empty() ? "(top level)" : path,
               "a key must be a name (got a map or list at line " +
                   std::to_string(kv.first.Mark().line + 1) + ")");
        const std::string& k = kv.first.Scalar();
        const int line = kv.first.Mark().line + 1;
        if (const auto [it, fresh] = seen.emplace(k, line); !fresh)
          fail(at + k, "duplicate key (lines " + std::to_string(it->second) + " and " +
                           std::to_string(line) + ")");
        keysUnique(kv.second, at + k);
      }
    } else if (n.IsSequence()) {
      for (size_t i = 0; i < n.size(); ++i)
        keysUnique(n[i], path + "[" + std::to_string(i) + "]");
    }
  }
  // A scalar list item: "FIELD[i]: expected a name (got a map or list)".
  std::string scalarItem(const YAML::Node& item, const std::string& field,
                         const std::string& what) const {
    if (!item.IsScalar()) fail(field, "expected " + what + " (got a map or list)");
    return item.Scalar();
  }

 private:
  std::string file_;
};

void readCamera(const Reader& r, const YAML::Node& n, const std::string& p, CameraEntry& e) {
  r.known(n, p,
          {"name",
           "driver",
           "id",
           "role",
           "width",
           "height",
           "offset_x",
           "offset_y",
           "pixel_format",
           "exposure_us",
           "gain_db",
           "white_balance_red",
           "white_balance_blue",
           "trigger",
           "trigger_line",
           "buffers",
           "packet_socket",
           "packet_resend",
           "packet_size",
           "packet_delay",
           "faults",
           "from_clip"});
  CameraConfig& c = e.config;
  c.name = r.get<std::string>(n, "name", p + "name", c.name);
  e.driver = r.get<std::string>(n, "driver", p + "driver", e.driver);
  if (e.driver != "sim" && e.driver != "aravis")
    r.fail(p + "driver", "expected sim or aravis (got '" + e.driver + "')");
  c.id = r.get<std::string>(n, "id", p + "id", c.id);
  const std::string role = r.get<std::string>(n, "role", p + "role", toString(e.role));
  if (!parseCameraRole(role, &e.role))
    r.fail(p + "role", "expected scanner or marker (got '" + role + "')");
  c.width = r.number<int>(n, "width", p + "width", c.width, 1, 16384, "px");
  c.height = r.number<int>(n, "height", p + "height", c.height, 1, 16384, "px");
  c.offset_x = r.number<int>(n, "offset_x", p + "offset_x", c.offset_x, 0, 16384, "px");
  c.offset_y = r.number<int>(n, "offset_y", p + "offset_y", c.offset_y, 0, 16384, "px");
  const std::string pf =
      r.get<std::string>(n, "pixel_format", p + "pixel_format", toString(c.pixel_format));
  if (!parsePixelFormat(pf, &c.pixel_format))
    r.fail(p + "pixel_format", "expected Mono8, BayerRG8 or RGB8 (got '" + pf + "')");
  // A second at most: the frame set's deadline (pipeline.set_timeout_ms) is checked against
  // it once the whole file is read.
  c.exposure_us =
      r.number<double>(n, "exposure_us", p + "exposure_us", c.exposure_us, 1, 1e6, "us");
  c.gain_db = r.number<double>(n, "gain_db", p + "gain_db", c.gain_db, -20, 60, "dB");
  c.white_balance_red = r.number<double>(n, "white_balance_red", p + "white_balance_red",
                                         c.white_balance_red, 0.1, 10);
  c.white_balance_blue = r.number<double>(n, "white_balance_blue", p + "white_balance_blue",
                                          c.white_balance_blue, 0.1, 10);
  const std::string trig = r.get<std::string>(n, "trigger", p + "trigger", toString(c.trigger));
  if (trig == "line")
    c.trigger = TriggerSource::kLine;
  else if (trig == "software")
    c.trigger = TriggerSource::kSoftware;
  else
    r.fail(p + "trigger", "expected line or software (got '" + trig + "')");
  c.trigger_line = r.get<std::string>(n, "trigger_line", p + "trigger_line", c.trigger_line);
  c.buffers = r.number<int>(n, "buffers", p + "buffers", c.buffers, 2, 256);
  c.packet_socket = r.get<bool>(n, "packet_socket", p + "packet_socket", c.packet_socket);
  c.packet_resend = r.get<bool>(n, "packet_resend", p + "packet_resend", c.packet_resend);
  c.packet_size =
      r.number<int>(n, "packet_size", p + "packet_size", c.packet_size, 0, 16384, "bytes");
  c.packet_delay =
      r.number<int>(n, "packet_delay", p + "packet_delay", c.packet_delay, 0, 1000000000, "ns");
  if (const YAML::Node f = n["faults"]) {
    const std::string fp = p + "faults.";
    r.known(f, fp,
            {"drop", "corrupt", "seed", "lost_from", "lost_until", "stall_from", "stall_until",
             "stall_ms", "silent_from", "silent_until"});
    SimFaults& s = e.faults;
    s.drop_probability = r.number<double>(f, "drop", fp + "drop", s.drop_probability, 0, 1);
    s.corrupt_probability =
        r.number<double>(f, "corrupt", fp + "corrupt", s.corrupt_probability, 0, 1);
    s.seed = r.get<uint64_t>(f, "seed", fp + "seed", s.seed);
    // Trigger numbers of the session; -1: never.
    constexpr int64_t kMaxSeq = int64_t{1} << 40;
    s.lost_from = r.number<int64_t>(f, "lost_from", fp + "lost_from", s.lost_from, -1, kMaxSeq);
    s.lost_until = r.number<int64_t>(f, "lost_until", fp + "lost_until", s.lost_until, -1, kMaxSeq);
    s.stall_from = r.number<int64_t>(f, "stall_from", fp + "stall_from", s.stall_from, -1, kMaxSeq);
    s.stall_until =
        r.number<int64_t>(f, "stall_until", fp + "stall_until", s.stall_until, -1, kMaxSeq);
    s.stall_ms = r.number<double>(f, "stall_ms", fp + "stall_ms", s.stall_ms, 0, 60000, "ms");
    s.silent_from =
        r.number<int64_t>(f, "silent_from", fp + "silent_from", s.silent_from, -1, kMaxSeq);
    s.silent_until =
        r.number<int64_t>(f, "silent_until", fp + "silent_until", s.silent_until, -1, kMaxSeq);
  }
}

}  // namespace

void camerasFromClip(DaemonConfig& cfg) {
  const CameraEntry& proto = cfg.camera_prototype;
  const fs::path rig_path = cfg.sim_clip / "rig.yaml";
  RigCalibration rig;
  try {
    rig = loadRig(rig_path);
  } catch (const CalibrationError& e) {
    throw ConfigError(cfg.source.string() + ": sim.clip: " + e.what());
  }
  cfg.cameras.clear();
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    CameraEntry e = proto;
    e.config.name = rig.cameras[i].name;
    e.config.id = "SIM-" + rig.cameras[i].name;
    e.config.width = rig.cameras[i].width;
    e.config.height = rig.cameras[i].height;
    e.role = rig.cameras[i].role;
    e.faults.seed = proto.faults.seed * 1000 + i;
    cfg.cameras.push_back(e);
  }
  if (cfg.calibration.empty()) cfg.calibration = rig_path;
}

double cameraLinkBitsPerSecond(const DaemonConfig& config, const CameraEntry& camera) {
  return camera.driver == "sim" ? linkBitsPerSecond(config.sim_link) : 1e9;
}

fs::path calibrationPath(const DaemonConfig& c) {
  if (!c.calibration.empty()) return c.calibration;
  return c.sim_clip.empty() ? fs::path() : c.sim_clip / "rig.yaml";
}

fs::path handModelPath(const DaemonConfig& c) {
  if (!c.hand_model.empty()) return c.hand_model;
  return c.sim_clip.empty() ? fs::path() : c.sim_clip / "hand.yaml";
}

namespace {
DaemonConfig readDaemonConfig(const fs::path& path);
}

DaemonConfig loadDaemonConfig(const fs::path& path) {
  try {
    return readDaemonConfig(path);
  } catch (const YAML::Exception& e) {
    // What the checks above did not foresee still names the file and the place in it.
    throw ConfigError(path.string() + ": " + e.what());
  }
}

namespace {
DaemonConfig readDaemonConfig(const fs::path& path) {
  const std::string file = path.string();
  YAML::Node root;
  std::error_code ec;
  if (fs::is_directory(path, ec))
    throw ConfigError(file + ": is a folder, not a configuration file");
  try {
    root = YAML::LoadFile(file);
  } catch (const YAML::BadFile&) {
    throw ConfigError(file + ": cannot read the configuration file");
  } catch (const YAML::Exception& e) {
    throw ConfigError(file + ": not valid YAML: " + e.what());
  }
  const Reader r(file);
  if (!root.IsMap()) r.fail("(top level)", "expected a map of settings");
  r.keysUnique(root, "");
  r.known(root, "",
          {"storage", "store", "calibration", "trigger", "projector", "sim", "pipeline", "cameras",
           "hand_model", "service"});
  DaemonConfig c;
  c.source = path;
  const fs::path base = path.parent_path();
  auto resolve = [&](const std::string& p) {
    return p.empty() || fs::path(p).is_absolute() ? fs::path(p) : base / p;
  };
  if (const YAML::Node s = root["storage"]) {
    r.known(s, "storage.", {"root"});
    c.storage_root =
        resolve(r.get<std::string>(s, "root", "storage.root", c.storage_root.string()));
  }
  if (const YAML::Node s = root["store"]) {
    r.known(
        s, "store.",
        {"roots", "codec", "segment_mb", "budget_mb", "compress_threads", "direct_io", "sync_ms"});
    if (const YAML::Node roots = s["roots"]) {
      if (!roots.IsSequence()) r.fail("store.roots", "expected a list of folders");
      for (size_t i = 0; i < roots.size(); ++i) {
        const std::string key = "store.roots[" + std::to_string(i) + "]";
        if (!roots[i].IsScalar() || roots[i].Scalar().empty()) r.fail(key, "expected a folder");
        c.store_roots.push_back(resolve(roots[i].Scalar()));
      }
    }
    const std::string codec =
        r.get<std::string>(s, "codec", "store.codec", store::toString(c.store_codec));
    if (!store::parseCodec(codec, &c.store_codec))
      r.fail("store.codec", "expected raw or lz4 (got '" + codec + "')");
    c.store_segment_mb =
        r.number<uint64_t>(s, "segment_mb", "store.segment_mb", 1024, 16, 1 << 20, "MB");
    c.store_budget_mb =
        r.number<uint64_t>(s, "budget_mb", "store.budget_mb", 2048, 16, 1 << 20, "MB");
    c.store_compress_threads = r.number<int>(s, "compress_threads", "store.compress_threads",
                                             c.store_compress_threads, 0, 256);
    c.store_direct_io = r.get<bool>(s, "direct_io", "store.direct_io", c.store_direct_io);
    c.store_sync_ms =
        r.number<int>(s, "sync_ms", "store.sync_ms", c.store_sync_ms, 0, 3600000, "ms");
  }
  c.calibration = resolve(r.get<std::string>(root, "calibration", "calibration", ""));
  c.hand_model = resolve(r.get<std::string>(root, "hand_model", "hand_model", ""));
  if (const YAML::Node t = root["trigger"]) {
    r.known(t, "trigger.",
            {"driver", "socket", "chip", "camera_line", "projector_line", "pulse_us", "active_low",
             "cut_from", "cut_until"});
    c.trigger_driver = r.get<std::string>(t, "driver", "trigger.driver", c.trigger_driver);
    if (c.trigger_driver != "sim" && c.trigger_driver != "wire" && c.trigger_driver != "gpiod" &&
        c.trigger_driver != "software")
      r.fail("trigger.driver",
             "expected sim, wire, gpiod or software (got '" + c.trigger_driver + "')");
    c.wire_socket = r.get<std::string>(t, "socket", "trigger.socket", c.wire_socket);
    c.gpiod.chip = r.get<std::string>(t, "chip", "trigger.chip", c.gpiod.chip);
    c.gpiod.camera_line =
        r.number<int>(t, "camera_line", "trigger.camera_line", c.gpiod.camera_line, -1, 4095);
    c.gpiod.projector_line = r.number<int>(t, "projector_line", "trigger.projector_line",
                                           c.gpiod.projector_line, -1, 4095);
    c.gpiod.pulse_us =
        r.number<int>(t, "pulse_us", "trigger.pulse_us", c.gpiod.pulse_us, 1, 100000, "us");
    c.gpiod.active_low = r.get<bool>(t, "active_low", "trigger.active_low", c.gpiod.active_low);
    // The sim line's fault: pulses of seqs [cut_from, cut_until) reach no camera.
    constexpr int64_t kMaxSeq = int64_t{1} << 40;
    c.sim_trigger_cut_from =
        r.number<int64_t>(t, "cut_from", "trigger.cut_from", c.sim_trigger_cut_from, -1, kMaxSeq);
    c.sim_trigger_cut_until = r.number<int64_t>(t, "cut_until", "trigger.cut_until",
                                                c.sim_trigger_cut_until, -1, kMaxSeq);
    if (c.trigger_driver != "sim" && (c.sim_trigger_cut_from >= 0 || c.sim_trigger_cut_until >= 0))
      r.fail("trigger.cut_from", "a fault of the sim trigger line (driver: sim) only");
    if (c.trigger_driver == "gpiod" && c.gpiod.camera_line < 0)
      r.fail("trigger.camera_line", "required for the gpiod driver");
  }
  if (const YAML::Node p = root["projector"]) {
    r.known(p, "projector.", {"mode", "every"});
    const std::string m = r.get<std::string>(p, "mode", "projector.mode", toString(c.projector));
    if (!parseProjectorMode(m, &c.projector))
      r.fail("projector.mode", "expected off, always, strobed or every_nth (got '" + m + "')");
    c.projector_every = r.number<int>(p, "every", "projector.every", c.projector_every, 1, 1000000);
  }
  if (const YAML::Node s = root["sim"]) {
    r.known(s, "sim.", {"clip", "poses", "link", "readout_us", "width", "height"});
    c.sim_clip = resolve(r.get<std::string>(s, "clip", "sim.clip", ""));
    c.sim_poses_set = static_cast<bool>(s["poses"]);
    c.sim_poses = r.number<int>(s, "poses", "sim.poses", c.sim_poses, 1, 100000);
    const std::string link = r.get<std::string>(s, "link", "sim.link", toString(c.sim_link));
    if (!parseSimLink(link, &c.sim_link))
      r.fail("sim.link", "expected gige, 10gige or none (got '" + link + "')");
    c.sim_readout_us =
        r.number<double>(s, "readout_us", "sim.readout_us", c.sim_readout_us, 0, 1e6, "us");
    c.sim_width = r.number<int>(s, "width", "sim.width", c.sim_width, 16, 16384, "px");
    c.sim_height = r.number<int>(s, "height", "sim.height", c.sim_height, 16, 16384, "px");
  }
  if (const YAML::Node p = root["pipeline"]) {
    r.known(p, "pipeline.",
            {"threads", "max_in_flight", "set_timeout_ms", "ring", "realtime", "arm_ms", "stages"});
    if (const YAML::Node st = p["stages"]) {
      if (!st.IsSequence() || st.size() == 0)
        r.fail("pipeline.stages", "expected a list of stages: " + stageNameList());
      c.stages.clear();
      for (size_t i = 0; i < st.size(); ++i) {
        const std::string name =
            r.scalarItem(st[i], "pipeline.stages[" + std::to_string(i) + "]", "a stage name");
        if (!findStage(name))
          r.fail("pipeline.stages[" + std::to_string(i) + "]",
                 "unknown stage '" + name + "' (known: " + stageNameList() + ")");
        c.stages.push_back(name);
      }
    }
    c.arm_ms = r.number<int>(p, "arm_ms", "pipeline.arm_ms", c.arm_ms, 0, 60000, "ms");
    c.threads = r.number<size_t>(p, "threads", "pipeline.threads", c.threads, 1, 256);
    c.max_in_flight =
        r.number<size_t>(p, "max_in_flight", "pipeline.max_in_flight", c.max_in_flight, 1, 4096);
    c.set_timeout_ms = r.number<int>(p, "set_timeout_ms", "pipeline.set_timeout_ms",
                                     c.set_timeout_ms, 1, 60000, "ms");
    // Frames per camera waiting for the assembler: each ring is allocated whole at start.
    c.ring_capacity = r.number<size_t>(p, "ring", "pipeline.ring", c.ring_capacity, 2, 65536);
    c.realtime = r.get<bool>(p, "realtime", "pipeline.realtime", c.realtime);
  }
  if (const YAML::Node sv = root["service"]) {
    r.known(sv, "service.",
            {"listen", "socket_group", "tls", "tokens", "metrics", "web", "max_streams"});
    ServiceConfig& o = c.service;
    o.listen = r.get<std::string>(sv, "listen", "service.listen", o.listen);
    if (o.listen.empty()) r.fail("service.listen", "expected unix:PATH or HOST:PORT (got '')");
    o.socket_group = r.get<std::string>(sv, "socket_group", "service.socket_group", o.socket_group);
    if (const YAML::Node t = sv["tls"]) {
      r.known(t, "service.tls.", {"cert", "key", "client_ca"});
      o.tls_cert = resolve(r.get<std::string>(t, "cert", "service.tls.cert", ""));
      o.tls_key = resolve(r.get<std::string>(t, "key", "service.tls.key", ""));
      o.tls_client_ca = resolve(r.get<std::string>(t, "client_ca", "service.tls.client_ca", ""));
      if (o.tls_cert.empty() != o.tls_key.empty())
        r.fail(o.tls_cert.empty() ? "service.tls.cert" : "service.tls.key",
               "missing: a certificate needs its key and a key its certificate");
    }
    o.tokens = resolve(r.get<std::string>(sv, "tokens", "service.tokens", ""));
    o.metrics = r.get<std::string>(sv, "metrics", "service.metrics", "");
    o.web = r.get<std::string>(sv, "web", "service.web", "");
    o.max_streams = r.number<int>(sv, "max_streams", "service.max_streams", o.max_streams, 1, 1024);
  }
  const YAML::Node cams = root["cameras"];
  if (!cams)
    r.fail("cameras", "missing: list the cameras, or {from_clip: true} for the simulated rig");
  if (cams.IsMap()) {
    CameraEntry proto;
    readCamera(r, cams, "cameras.", proto);
    if (!r.get<bool>(cams, "from_clip", "cameras.from_clip", false))
      r.fail("cameras", "a map must say from_clip: true (or give a list of cameras)");
    c.cameras_from_clip = true;
    c.camera_prototype = proto;  // expanded by camerasFromClip once the clip is known
  } else if (cams.IsSequence()) {
    std::set<std::string> names;
    for (size_t i = 0; i < cams.size(); ++i) {
      CameraEntry e;
      readCamera(r, cams[i], "cameras[" + std::to_string(i) + "].", e);
      if (e.config.name.empty()) r.fail("cameras[" + std::to_string(i) + "].name", "missing");
      if (!names.insert(e.config.name).second)
        r.fail("cameras[" + std::to_string(i) + "].name", "duplicate '" + e.config.name + "'");
      if (e.driver == "aravis" && e.config.id.empty())
        r.fail("cameras[" + std::to_string(i) + "].id",
               "required for aravis (serial, user id or address)");
      c.cameras.push_back(e);
    }
  } else {
    r.fail("cameras", "expected a list of cameras");
  }
  // Files named here must be there now: a session would copy a missing calibration as ''
  // and `handscan process` would fail on it long after the recording.
  for (const auto& [key, f] :
       {std::pair{"calibration", c.calibration}, std::pair{"hand_model", c.hand_model}})
    if (!f.empty() && !fs::is_regular_file(f, ec)) r.fail(key, "no such file '" + f.string() + "'");
  // A frame that cannot arrive before its set's deadline leaves every set without it.
  auto deadline = [&](const CameraEntry& e, const std::string& field) {
    const double arrive_us = e.config.exposure_us + (e.driver == "sim" ? c.sim_readout_us : 0);
    if (arrive_us >= c.set_timeout_ms * 1000.0)
      r.fail(field,
             show(e.config.exposure_us) + " us" +
                 (e.driver == "sim" ? " plus sim.readout_us " + show(c.sim_readout_us) + " us"
                                    : std::string()) +
                 " is longer than pipeline.set_timeout_ms " + std::to_string(c.set_timeout_ms) +
                 " ms: every frame set would leave without this camera's frame");
  };
  if (c.cameras_from_clip) deadline(c.camera_prototype, "cameras.exposure_us");
  for (size_t i = 0; i < c.cameras.size(); ++i)
    deadline(c.cameras[i], "cameras[" + std::to_string(i) + "].exposure_us");
  return c;
}
}  // namespace

}  // namespace handscan
