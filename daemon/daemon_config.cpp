#include "daemon/daemon_config.h"

#include <yaml-cpp/yaml.h>

#include <set>

namespace handscan {
namespace fs = std::filesystem;
namespace {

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
  void known(const YAML::Node& n, const std::string& prefix,
             const std::set<std::string>& keys) const {
    if (!n || !n.IsMap()) return;
    for (const auto& kv : n) {
      const std::string k = kv.first.as<std::string>();
      if (!keys.count(k)) fail(prefix + k, "unknown key");
    }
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
  if (role == "scanner")
    e.role = CameraRole::kScanner;
  else if (role == "marker")
    e.role = CameraRole::kMarker;
  else
    r.fail(p + "role", "expected scanner or marker (got '" + role + "')");
  c.width = r.get<int>(n, "width", p + "width", c.width);
  c.height = r.get<int>(n, "height", p + "height", c.height);
  if (c.width <= 0 || c.height <= 0)
    r.fail(p + "width", "size must be positive (got " + std::to_string(c.width) + "x" +
                            std::to_string(c.height) + ")");
  c.offset_x = r.get<int>(n, "offset_x", p + "offset_x", c.offset_x);
  c.offset_y = r.get<int>(n, "offset_y", p + "offset_y", c.offset_y);
  const std::string pf =
      r.get<std::string>(n, "pixel_format", p + "pixel_format", toString(c.pixel_format));
  if (!parsePixelFormat(pf, &c.pixel_format))
    r.fail(p + "pixel_format", "expected Mono8, BayerRG8 or RGB8 (got '" + pf + "')");
  c.exposure_us = r.get<double>(n, "exposure_us", p + "exposure_us", c.exposure_us);
  if (!(c.exposure_us > 0))
    r.fail(p + "exposure_us", "must be positive (got " + std::to_string(c.exposure_us) + ")");
  c.gain_db = r.get<double>(n, "gain_db", p + "gain_db", c.gain_db);
  c.white_balance_red =
      r.get<double>(n, "white_balance_red", p + "white_balance_red", c.white_balance_red);
  c.white_balance_blue =
      r.get<double>(n, "white_balance_blue", p + "white_balance_blue", c.white_balance_blue);
  for (const auto& [key, v] : {std::pair{"white_balance_red", c.white_balance_red},
                               std::pair{"white_balance_blue", c.white_balance_blue}})
    if (!(v >= 0.1 && v <= 10)) r.fail(p + key, "must be 0.1..10 (got " + std::to_string(v) + ")");
  const std::string trig = r.get<std::string>(n, "trigger", p + "trigger", toString(c.trigger));
  if (trig == "line")
    c.trigger = TriggerSource::kLine;
  else if (trig == "software")
    c.trigger = TriggerSource::kSoftware;
  else
    r.fail(p + "trigger", "expected line or software (got '" + trig + "')");
  c.trigger_line = r.get<std::string>(n, "trigger_line", p + "trigger_line", c.trigger_line);
  c.buffers = r.get<int>(n, "buffers", p + "buffers", c.buffers);
  if (c.buffers < 2 || c.buffers > 256)
    r.fail(p + "buffers", "must be 2..256 (got " + std::to_string(c.buffers) + ")");
  c.packet_socket = r.get<bool>(n, "packet_socket", p + "packet_socket", c.packet_socket);
  c.packet_resend = r.get<bool>(n, "packet_resend", p + "packet_resend", c.packet_resend);
  c.packet_size = r.get<int>(n, "packet_size", p + "packet_size", c.packet_size);
  c.packet_delay = r.get<int>(n, "packet_delay", p + "packet_delay", c.packet_delay);
  if (const YAML::Node f = n["faults"]) {
    const std::string fp = p + "faults.";
    r.known(f, fp,
            {"drop", "corrupt", "seed", "lost_from", "lost_until", "stall_from", "stall_until",
             "stall_ms"});
    SimFaults& s = e.faults;
    s.drop_probability = r.get<double>(f, "drop", fp + "drop", s.drop_probability);
    if (s.drop_probability < 0 || s.drop_probability > 1) r.fail(fp + "drop", "must be 0..1");
    s.corrupt_probability = r.get<double>(f, "corrupt", fp + "corrupt", s.corrupt_probability);
    s.seed = r.get<uint64_t>(f, "seed", fp + "seed", s.seed);
    s.lost_from = r.get<int64_t>(f, "lost_from", fp + "lost_from", s.lost_from);
    s.lost_until = r.get<int64_t>(f, "lost_until", fp + "lost_until", s.lost_until);
    s.stall_from = r.get<int64_t>(f, "stall_from", fp + "stall_from", s.stall_from);
    s.stall_until = r.get<int64_t>(f, "stall_until", fp + "stall_until", s.stall_until);
    s.stall_ms = r.get<double>(f, "stall_ms", fp + "stall_ms", s.stall_ms);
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

DaemonConfig loadDaemonConfig(const fs::path& path) {
  const std::string file = path.string();
  YAML::Node root;
  try {
    root = YAML::LoadFile(file);
  } catch (const YAML::BadFile&) {
    throw ConfigError(file + ": cannot read the configuration file");
  } catch (const YAML::Exception& e) {
    throw ConfigError(file + ": not valid YAML: " + e.what());
  }
  const Reader r(file);
  if (!root.IsMap()) r.fail("(top level)", "expected a map of settings");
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
    const int seg = r.get<int>(s, "segment_mb", "store.segment_mb", 1024);
    if (seg < 16 || seg > 1 << 20)
      r.fail("store.segment_mb", "must be 16..1048576 (got " + std::to_string(seg) + ")");
    c.store_segment_mb = static_cast<uint64_t>(seg);
    const int budget = r.get<int>(s, "budget_mb", "store.budget_mb", 2048);
    if (budget < 16 || budget > 1 << 20)
      r.fail("store.budget_mb", "must be 16..1048576 (got " + std::to_string(budget) + ")");
    c.store_budget_mb = static_cast<uint64_t>(budget);
    c.store_compress_threads =
        r.get<int>(s, "compress_threads", "store.compress_threads", c.store_compress_threads);
    if (c.store_compress_threads < 0 || c.store_compress_threads > 256)
      r.fail("store.compress_threads",
             "must be 0..256 (got " + std::to_string(c.store_compress_threads) + ")");
    c.store_direct_io = r.get<bool>(s, "direct_io", "store.direct_io", c.store_direct_io);
    c.store_sync_ms = r.get<int>(s, "sync_ms", "store.sync_ms", c.store_sync_ms);
    if (c.store_sync_ms < 0 || c.store_sync_ms > 3600000)
      r.fail("store.sync_ms", "must be 0..3600000 (got " + std::to_string(c.store_sync_ms) + ")");
  }
  c.calibration = resolve(r.get<std::string>(root, "calibration", "calibration", ""));
  c.hand_model = resolve(r.get<std::string>(root, "hand_model", "hand_model", ""));
  if (const YAML::Node t = root["trigger"]) {
    r.known(
        t, "trigger.",
        {"driver", "socket", "chip", "camera_line", "projector_line", "pulse_us", "active_low"});
    c.trigger_driver = r.get<std::string>(t, "driver", "trigger.driver", c.trigger_driver);
    if (c.trigger_driver != "sim" && c.trigger_driver != "wire" && c.trigger_driver != "gpiod" &&
        c.trigger_driver != "software")
      r.fail("trigger.driver",
             "expected sim, wire, gpiod or software (got '" + c.trigger_driver + "')");
    c.wire_socket = r.get<std::string>(t, "socket", "trigger.socket", c.wire_socket);
    c.gpiod.chip = r.get<std::string>(t, "chip", "trigger.chip", c.gpiod.chip);
    c.gpiod.camera_line = r.get<int>(t, "camera_line", "trigger.camera_line", c.gpiod.camera_line);
    c.gpiod.projector_line =
        r.get<int>(t, "projector_line", "trigger.projector_line", c.gpiod.projector_line);
    c.gpiod.pulse_us = r.get<int>(t, "pulse_us", "trigger.pulse_us", c.gpiod.pulse_us);
    if (c.gpiod.pulse_us < 1 || c.gpiod.pulse_us > 100000)
      r.fail("trigger.pulse_us",
             "must be 1..100000 (got " + std::to_string(c.gpiod.pulse_us) + ")");
    c.gpiod.active_low = r.get<bool>(t, "active_low", "trigger.active_low", c.gpiod.active_low);
    if (c.trigger_driver == "gpiod" && c.gpiod.camera_line < 0)
      r.fail("trigger.camera_line", "required for the gpiod driver");
  }
  if (const YAML::Node p = root["projector"]) {
    r.known(p, "projector.", {"mode", "every"});
    const std::string m = r.get<std::string>(p, "mode", "projector.mode", toString(c.projector));
    if (!parseProjectorMode(m, &c.projector))
      r.fail("projector.mode", "expected off, always, strobed or every_nth (got '" + m + "')");
    c.projector_every = r.get<int>(p, "every", "projector.every", c.projector_every);
    if (c.projector_every < 1) r.fail("projector.every", "must be >= 1");
  }
  if (const YAML::Node s = root["sim"]) {
    r.known(s, "sim.", {"clip", "poses", "link", "readout_us", "width", "height"});
    c.sim_clip = resolve(r.get<std::string>(s, "clip", "sim.clip", ""));
    c.sim_poses = r.get<int>(s, "poses", "sim.poses", c.sim_poses);
    if (c.sim_poses < 1) r.fail("sim.poses", "must be >= 1");
    const std::string link = r.get<std::string>(s, "link", "sim.link", toString(c.sim_link));
    if (!parseSimLink(link, &c.sim_link))
      r.fail("sim.link", "expected gige, 10gige or none (got '" + link + "')");
    c.sim_readout_us = r.get<double>(s, "readout_us", "sim.readout_us", c.sim_readout_us);
    c.sim_width = r.get<int>(s, "width", "sim.width", c.sim_width);
    c.sim_height = r.get<int>(s, "height", "sim.height", c.sim_height);
  }
  if (const YAML::Node p = root["pipeline"]) {
    r.known(p, "pipeline.",
            {"threads", "max_in_flight", "set_timeout_ms", "ring", "realtime", "arm_ms", "stages"});
    if (const YAML::Node st = p["stages"]) {
      if (!st.IsSequence() || st.size() == 0)
        r.fail("pipeline.stages", "expected a list of stages: frame-stats, markers, oneshot");
      c.stages.clear();
      for (size_t i = 0; i < st.size(); ++i) {
        const std::string name = st[i].as<std::string>();
        if (name != "frame-stats" && name != "markers" && name != "oneshot")
          r.fail("pipeline.stages[" + std::to_string(i) + "]",
                 "unknown stage '" + name + "' (known: frame-stats, markers, oneshot)");
        c.stages.push_back(name);
      }
    }
    c.arm_ms = r.get<int>(p, "arm_ms", "pipeline.arm_ms", c.arm_ms);
    if (c.arm_ms < 0 || c.arm_ms > 60000)
      r.fail("pipeline.arm_ms", "must be 0..60000 (got " + std::to_string(c.arm_ms) + ")");
    c.threads = r.get<size_t>(p, "threads", "pipeline.threads", c.threads);
    c.max_in_flight = r.get<size_t>(p, "max_in_flight", "pipeline.max_in_flight", c.max_in_flight);
    c.set_timeout_ms = r.get<int>(p, "set_timeout_ms", "pipeline.set_timeout_ms", c.set_timeout_ms);
    c.ring_capacity = r.get<size_t>(p, "ring", "pipeline.ring", c.ring_capacity);
    c.realtime = r.get<bool>(p, "realtime", "pipeline.realtime", c.realtime);
    if (c.threads < 1 || c.threads > 256) r.fail("pipeline.threads", "must be 1..256");
    if (c.max_in_flight < 1) r.fail("pipeline.max_in_flight", "must be >= 1");
    if (c.set_timeout_ms < 1) r.fail("pipeline.set_timeout_ms", "must be >= 1");
    if (c.ring_capacity < 2) r.fail("pipeline.ring", "must be >= 2");
  }
  if (const YAML::Node sv = root["service"]) {
    r.known(sv, "service.", {"listen", "socket_group", "tls", "tokens", "metrics", "max_streams"});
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
    o.max_streams = r.get<int>(sv, "max_streams", "service.max_streams", o.max_streams);
    if (o.max_streams < 1 || o.max_streams > 1024)
      r.fail("service.max_streams", "must be 1..1024 (got " + std::to_string(o.max_streams) + ")");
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
  return c;
}

}  // namespace handscan
