// The session manifest, <session>/manifest.json (docs/session-format.md): what a session is
// (name, state, who started it, when, its rate, cameras, store figures, losses, metadata).
// The daemon's SessionRecorder writes it; the daemon at start (unfinished sessions repaired),
// the service (ListSessions, GetSession), repair, Recording, calibration (the board in its
// metadata) and `handscan session` read it, all through this one reader.
//
// One error policy: SessionManifest::read() returns nothing when there is no manifest and
// throws ManifestError, naming the file, when there is one that cannot be read, is not JSON or
// is not a JSON object. The typed accessors never throw: a field of another type than the
// daemon writes reads as missing. Each caller decides what a damaged manifest costs it.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace handscan::store {

inline constexpr const char* kManifestFile = "manifest.json";

// The states a manifest records: the daemon's session states as it last wrote them, and
// `interrupted`, which repair writes for a session a daemon left unfinished.
enum class ManifestState {
  kUnknown,
  kStarting,
  kRunning,
  kStopping,
  kFinished,
  kFailed,
  kInterrupted
};
const char* toString(ManifestState state);
// kUnknown for anything that is not one of the names above.
ManifestState parseManifestState(std::string_view name);
// Starting, running or stopping: a daemon was still recording it when it last wrote.
bool isUnfinished(ManifestState state);

// what(): "<path>: unreadable (<why>)"; the readers that go on without it say so in their
// own words from path() and why().
class ManifestError : public std::invalid_argument {
 public:
  explicit ManifestError(const std::string& what) : std::invalid_argument(what) {}
  ManifestError(const std::filesystem::path& path, const std::string& why)
      : std::invalid_argument(path.string() + ": unreadable (" + why + ")"),
        path_(path),
        why_(why) {}
  const std::filesystem::path& path() const { return path_; }
  const std::string& why() const { return why_; }

 private:
  std::filesystem::path path_;
  std::string why_;
};

class SessionManifest {
 public:
  explicit SessionManifest(nlohmann::json doc = nlohmann::json::object());

  // <session>/manifest.json, or nothing when the session has none. Throws ManifestError.
  static std::optional<SessionManifest> read(const std::filesystem::path& session);
  // Replaces <session>/manifest.json atomically (store::writeFileAtomic; StoreError on a full
  // disk, the old file left whole).
  void write(const std::filesystem::path& session) const;

  ManifestState state() const;
  std::string stateName() const;  // as written; "" when missing
  void setState(ManifestState state);
  std::string name(const std::string& otherwise) const;
  std::string error() const;  // "" when none

  // A string, integer or object field, or `otherwise` when missing or of another type.
  std::string text(const char* key, const std::string& otherwise = "") const;
  int64_t integer(const char* key, int64_t otherwise = 0) const;
  const nlohmann::json* object(const char* key) const;

  const nlohmann::json& json() const { return doc_; }
  nlohmann::json& json() { return doc_; }

 private:
  nlohmann::json doc_;
};

}  // namespace handscan::store
