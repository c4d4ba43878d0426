// `preview` (Results.GetPreview) and `mesh` (Results.GetMesh): a JPEG or a PLY into a file.
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>

#include "cli/checks.h"
#include "clients/handscanctl/command_parts.h"
#include "clients/handscanctl/json.h"

namespace handscan::ctl {
namespace {

struct PreviewArgs {
  std::string camera, out;
  int quality = 0, max_width = 0;
};

struct MeshArgs {
  uint64_t seq = 0;
  std::string out;
};

// Written beside the file and renamed over it: a reader never sees half a file.
void writeFile(const std::string& path, const std::string& bytes) {
  const std::string tmp = path + ".partial-" + std::to_string(::getpid());
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw std::runtime_error("--out: cannot write '" + path + "': " + std::strerror(errno));
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    f.close();
    if (!f) {
      std::filesystem::remove(tmp);
      throw std::runtime_error("--out: writing '" + path + "' failed: " + std::strerror(errno));
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp);
    throw std::runtime_error("--out: cannot write '" + path + "': " + ec.message());
  }
}

// Refused before the call: nothing to fetch if the file cannot be written.
void checkOutDir(const std::string& path) {
  const auto dir = std::filesystem::absolute(path).parent_path();
  if (!std::filesystem::is_directory(dir))
    throw std::invalid_argument("--out: no such directory '" + dir.string() + "' (got '" + path +
                                "')");
}

std::string kb(size_t bytes) {
  return std::to_string((bytes + 512) / 1024) + " kB";
}

// A fetched file: `payload` (the field `field` of `m`) written to `out`, then said: with --json
// as `m` without the payload and with its bytes and out, else as say's text, " -> out (size)".
template <typename Message>
void saveFetched(Connection& c, Io& io, Message& m, std::string* payload, const char* field,
                 const std::string& out, const std::function<void(std::ostream&)>& say) {
  writeFile(out, *payload);
  const size_t bytes = payload->size();
  if (c.options().json) {
    payload->clear();
    nlohmann::ordered_json j = toJsonValue(m);
    j.erase(field);
    j["bytes"] = bytes;
    j["out"] = out;
    io.out << j.dump() << "\n";
  } else {
    say(io.out);
    io.out << " -> " << out << " (" << kb(bytes) << ")\n";
  }
}

int preview(Connection& c, Io& io, const PreviewArgs& a) {
  checkOutDir(a.out);
  v1::GetPreviewRequest req;
  req.set_camera(a.camera);
  req.set_quality(a.quality);
  req.set_max_width(a.max_width);
  v1::Preview p = c.call(c.results(), &v1::Results::Stub::GetPreview, req);
  if (p.jpeg().empty()) throw std::runtime_error("the daemon sent an empty preview of " + a.camera);
  saveFetched(c, io, p, p.mutable_jpeg(), "jpeg", a.out, [&](std::ostream& o) {
    o << "preview: " << p.camera() << " seq " << p.seq() << " " << p.width() << "x" << p.height();
  });
  return 0;
}

int mesh(Connection& c, Io& io, const MeshArgs& a) {
  checkOutDir(a.out);
  v1::GetMeshRequest req;
  req.set_seq(a.seq);
  v1::Mesh m = c.call(c.results(), &v1::Results::Stub::GetMesh, req);
  if (m.ply().empty()) throw std::runtime_error("the daemon sent an empty mesh");
  saveFetched(c, io, m, m.mutable_ply(), "ply", a.out, [&](std::ostream& o) {
    o << "mesh: seq " << m.seq() << " " << m.vertices() << " vertices " << m.triangles()
      << " triangles";
  });
  return 0;
}

}  // namespace

void addFetchCommands(CLI::App& app, Invocation& inv) {
  auto p = std::make_shared<PreviewArgs>();
  CLI::App* pv = addLeaf(&app, inv, "preview",
                         "The latest frame of one camera of the running session, as JPEG",
                         [p](Connection& c, Io& io) { return preview(c, io, *p); });
  pv->add_option("CAMERA", p->camera, "Camera name (cam_07) or rig index")->required();
  pv->add_option("--out", p->out, "JPEG file to write")->required();
  pv->add_option("--quality", p->quality, "JPEG quality 1..100 (default: the daemon's, 85)")
      ->check(CLI::Range(1, 100));
  pv->add_option("--max-width", p->max_width, "Scale down to at most this width (px)")
      ->check(CLI::Range(16, 16384));  // the daemon's limits

  auto m = std::make_shared<MeshArgs>();
  CLI::App* me = addLeaf(&app, inv, "mesh", "The fused one-shot mesh of a recent frame set, as PLY",
                         [m](Connection& c, Io& io) { return mesh(c, io, *m); });
  me->add_option("--seq", m->seq, "Frame set (default: the latest with a mesh)")
      ->check(cli::count());
  me->add_option("--out", m->out, "PLY file to write")->required();
}

}  // namespace handscan::ctl
