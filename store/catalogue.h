// The sessions under a storage root, <root>/sessions/<name>/: the one place that lists them
// and that repairs those a previous daemon left unfinished (handscand at start, the service's
// ListSessions).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "store/reader.h"

namespace handscan::store {

// The session folders under <storage_root>/sessions, by name; none when there is no such folder.
std::vector<std::filesystem::path> sessionFolders(const std::filesystem::path& storage_root);

struct UnfinishedSession {
  std::filesystem::path session;
  std::string state;    // what its manifest said (starting, running, stopping)
  RepairReport report;  // what the repair did, when `error` is empty
  std::string error;    // why it was not repaired (another process records it, unreadable, ...)
};

// Every session with a frame store whose manifest says it never finished (killed, power lost):
// marked interrupted, its commit log completed from the segments (repairSession). A session
// another process still records keeps its lock and is left alone (its `error` says so).
std::vector<UnfinishedSession> repairUnfinished(const std::filesystem::path& storage_root);

}  // namespace handscan::store
