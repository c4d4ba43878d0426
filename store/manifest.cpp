#include "store/manifest.h"

#include <fstream>

#include "core/enum_names.h"
#include "store/layout.h"

namespace handscan::store {

namespace fs = std::filesystem;

constexpr EnumName<ManifestState> kManifestStateNames[] = {
    {ManifestState::kUnknown, ""},
    {ManifestState::kStarting, "starting"},
    {ManifestState::kRunning, "running"},
    {ManifestState::kStopping, "stopping"},
    {ManifestState::kFinished, "finished"},
    {ManifestState::kFailed, "failed"},
    {ManifestState::kInterrupted, "interrupted"}};

const char* toString(ManifestState state) {
  return nameIn(kManifestStateNames, state, "");
}

ManifestState parseManifestState(std::string_view name) {
  ManifestState s = ManifestState::kUnknown;  // also the state of "" and of a name it lacks
  parseByName(name, kManifestStateNames, &s);
  return s;
}

bool isUnfinished(ManifestState state) {
  return state == ManifestState::kStarting || state == ManifestState::kRunning ||
         state == ManifestState::kStopping;
}

SessionManifest::SessionManifest(nlohmann::json doc) : doc_(std::move(doc)) {
  if (!doc_.is_object()) throw ManifestError("a session manifest is a JSON object");
}

std::optional<SessionManifest> SessionManifest::read(const fs::path& session) {
  const fs::path path = session / kManifestFile;
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::nullopt;
  std::ifstream f(path);
  if (!f) throw ManifestError(path, "cannot be read");
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception& e) {
    throw ManifestError(path, e.what());
  }
  if (!doc.is_object()) throw ManifestError(path, "not a JSON object");
  return SessionManifest(std::move(doc));
}

void SessionManifest::write(const fs::path& session) const {
  writeFileAtomic(session / kManifestFile, doc_.dump(2) + "\n");
}

ManifestState SessionManifest::state() const {
  return parseManifestState(stateName());
}

std::string SessionManifest::stateName() const {
  return text("state");
}

void SessionManifest::setState(ManifestState state) {
  doc_["state"] = toString(state);
}

std::string SessionManifest::name(const std::string& otherwise) const {
  return text("name", otherwise);
}

std::string SessionManifest::error() const {
  return text("error");
}

std::string SessionManifest::text(const char* key, const std::string& otherwise) const {
  const auto it = doc_.find(key);
  return it != doc_.end() && it->is_string() ? it->get<std::string>() : otherwise;
}

int64_t SessionManifest::integer(const char* key, int64_t otherwise) const {
  const auto it = doc_.find(key);
  return it != doc_.end() && it->is_number_integer() ? it->get<int64_t>() : otherwise;
}

const nlohmann::json* SessionManifest::object(const char* key) const {
  const auto it = doc_.find(key);
  return it != doc_.end() && it->is_object() ? &*it : nullptr;
}

}  // namespace handscan::store
