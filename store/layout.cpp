#include "store/layout.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

namespace handscan::store {
namespace fs = std::filesystem;
using nlohmann::json;

fs::path StoreLayout::rootDir(const fs::path& session, int root) const {
  const fs::path& r = roots.at(static_cast<size_t>(root));
  if (r == ".") return session;
  return r.is_absolute() ? r : session / r;
}

fs::path StoreLayout::segmentPath(const fs::path& session, size_t camera, uint32_t segment) const {
  char name[32];
  std::snprintf(name, sizeof name, "seg_%06u.hsr", segment);
  return rootDir(session, rootOf(camera)) / "frames" / cameras.at(camera) / name;
}

void saveLayout(const fs::path& session, const StoreLayout& l) {
  json j = {{"format", "handscan-store/1"},
            {"codec", toString(l.codec)},
            {"segment_bytes", l.segment_bytes},
            {"header_bytes", kHeaderBytes},
            {"record_align", kRecordAlign},
            {"cameras", l.cameras},
            {"roots", json::array()}};
  for (const auto& r : l.roots)
    j["roots"].push_back(r.string());
  const fs::path tmp = session / "store.json.tmp";
  {
    std::ofstream f(tmp);
    f << j.dump(2) << "\n";
    if (!f) throw StoreError(tmp.string() + ": cannot write");
  }
  const int fd = ::open(tmp.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
  fs::rename(tmp, session / "store.json");
}

StoreLayout loadLayout(const fs::path& session) {
  const fs::path p = session / "store.json";
  std::ifstream f(p);
  if (!f) throw StoreError(p.string() + ": cannot read (is this a session recorded with frames?)");
  json j;
  try {
    j = json::parse(f);
  } catch (const std::exception& e) {
    throw StoreError(p.string() + ": not JSON: " + e.what());
  }
  auto field = [&](const char* key) -> const json& {
    if (!j.contains(key)) throw StoreError(p.string() + ": " + key + ": missing");
    return j[key];
  };
  auto bad = [&](const char* key, const std::string& expected) {
    return StoreError(p.string() + ": " + key + ": expected " + expected + " (got '" +
                      j[key].dump() + "')");
  };
  if (field("format") != "handscan-store/1") throw bad("format", "handscan-store/1");
  StoreLayout l;
  if (!field("codec").is_string() || !parseCodec(j["codec"].get<std::string>(), &l.codec))
    throw bad("codec", "raw or lz4");
  if (!field("segment_bytes").is_number_unsigned() || j["segment_bytes"].get<uint64_t>() == 0)
    throw bad("segment_bytes", "a positive integer");
  l.segment_bytes = j["segment_bytes"].get<uint64_t>();
  if (field("header_bytes") != kHeaderBytes) throw bad("header_bytes", "512");
  if (!field("cameras").is_array() || j["cameras"].empty())
    throw bad("cameras", "a list of camera names");
  for (const auto& c : j["cameras"]) {
    if (!c.is_string() || c.get<std::string>().empty()) throw bad("cameras", "names");
    l.cameras.push_back(c.get<std::string>());
  }
  if (!field("roots").is_array() || j["roots"].empty()) throw bad("roots", "a list of folders");
  for (const auto& r : j["roots"]) {
    if (!r.is_string()) throw bad("roots", "folder names");
    l.roots.emplace_back(r.get<std::string>());
  }
  return l;
}

std::string encodeSetLine(const SetLine& s) {
  json j = {{"seq", s.seq}};
  if (!s.dropped.empty()) {
    j["dropped"] = s.dropped;
  } else {
    j["outcome"] = s.outcome;
    j["trigger_ns"] = s.trigger_ns;
    json r = json::array();
    for (const auto& x : s.records)
      r.push_back({x.camera, x.segment, x.offset});
    j["records"] = r;
    if (s.recovered) j["recovered"] = true;
  }
  return j.dump() + "\n";
}

std::optional<SetLine> decodeSetLine(const std::string& text, std::string* why) {
  auto fail = [&](const std::string& w) -> std::optional<SetLine> {
    if (why) *why = w;
    return std::nullopt;
  };
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception&) {
    return fail("not a whole JSON line");
  }
  if (!j.is_object() || !j.contains("seq") || !j["seq"].is_number_unsigned())
    return fail("seq: missing or not a non-negative integer");
  SetLine s;
  s.seq = j["seq"].get<uint64_t>();
  if (j.contains("dropped")) {
    // An empty cause would read as a recorded set without records.
    if (!j["dropped"].is_string() || j["dropped"].get<std::string>().empty())
      return fail("dropped: expected a cause (got " + j["dropped"].dump() + ")");
    s.dropped = j["dropped"].get<std::string>();
    return s;
  }
  if (!j.contains("outcome") || !j["outcome"].is_string()) return fail("outcome: missing");
  s.outcome = j["outcome"].get<std::string>();
  // Informational: a time that is no integer, or past int64, reads as unknown (0).
  if (j.contains("trigger_ns") && j["trigger_ns"].is_number_integer() &&
      (!j["trigger_ns"].is_number_unsigned() ||
       j["trigger_ns"].get<uint64_t>() <= static_cast<uint64_t>(INT64_MAX)))
    s.trigger_ns = j["trigger_ns"].get<int64_t>();
  if (!j.contains("records") || !j["records"].is_array()) return fail("records: missing");
  for (const auto& r : j["records"]) {
    // A camera past int or a segment past u32 would be read as another one, not refused.
    if (!r.is_array() || r.size() != 3 || !r[0].is_number_unsigned() ||
        !r[1].is_number_unsigned() || !r[2].is_number_unsigned() ||
        r[0].get<uint64_t>() > static_cast<uint64_t>(INT_MAX) || r[1].get<uint64_t>() > UINT32_MAX)
      return fail("records: expected [camera, segment, offset] (got " + r.dump() + ")");
    s.records.push_back({r[0].get<int>(), r[1].get<uint32_t>(), r[2].get<uint64_t>()});
  }
  // Informational too: anything but true or false reads as false.
  s.recovered =
      j.contains("recovered") && j["recovered"].is_boolean() && j["recovered"].get<bool>();
  return s;
}

void writeFileAtomic(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw StoreError(tmp.string() + ": cannot create: " + std::strerror(errno));
  size_t off = 0;
  int err = 0;
  while (off < text.size()) {
    const ssize_t n = ::write(fd, text.data() + off, text.size() - off);
    if (n > 0) {
      off += static_cast<size_t>(n);
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else {
      err = n < 0 ? errno : ENOSPC;
      break;
    }
  }
  if (err == 0 && ::fsync(fd) != 0) err = errno;
  ::close(fd);
  std::error_code ec;
  if (err == 0) fs::rename(tmp, path, ec);
  if (err != 0 || ec) {
    fs::remove(tmp, ec);  // the previous file stays whole
    throw StoreError(path.string() +
                     ": cannot write: " + (err ? std::strerror(err) : ec.message()));
  }
}

}  // namespace handscan::store
