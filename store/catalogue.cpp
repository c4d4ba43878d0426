#include "store/catalogue.h"

#include <algorithm>

#include "store/manifest.h"

namespace handscan::store {
namespace fs = std::filesystem;

std::vector<fs::path> sessionFolders(const fs::path& storage_root) {
  std::vector<fs::path> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(storage_root / "sessions", ec))
    if (e.is_directory(ec)) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<UnfinishedSession> repairUnfinished(const fs::path& storage_root) {
  std::vector<UnfinishedSession> out;
  for (const fs::path& dir : sessionFolders(storage_root)) {
    if (!fs::exists(dir / "store.json")) continue;
    UnfinishedSession u;
    u.session = dir;
    try {
      // No manifest but a store: killed while it started (repairSession writes one).
      const auto m = SessionManifest::read(dir);
      if (m && !isUnfinished(m->state())) continue;
      u.state = m ? m->stateName() : "no manifest";
      u.report = repairSession(dir);
    } catch (const std::exception& ex) {
      u.error = ex.what();
    }
    out.push_back(std::move(u));
  }
  return out;
}

}  // namespace handscan::store
