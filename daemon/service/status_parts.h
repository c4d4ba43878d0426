// How the service reports what the daemon knows: a session (live, or from its folder's
// manifest), a camera's counters, the trigger's lateness, the store. Pure mappings into
// handscan.v1 messages, so that each can be tested without a rig (tests/unit/service);
// RigController::status() and the session calls put them together.
#pragma once

#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>

#include "daemon/session.h"
#include "drivers/camera/camera_device.h"
#include "handscan/v1/control.pb.h"
#include "handscan/v1/monitor.pb.h"
#include "store/writer.h"

namespace handscan::service {

v1::CameraState cameraStateOf(CameraState s);

// A session from its manifest (`dir` the session's folder, for its path and, where the manifest
// has no name, its name). Throws nlohmann::json's errors where a field has another type than
// the daemon writes.
v1::SessionInfo sessionInfoOf(const nlohmann::json& manifest, const std::filesystem::path& dir);
// The session in folder `dir`: nullopt without a manifest; a manifest that is not JSON, or whose
// fields have other types, gives the session with an error saying so, never an exception.
std::optional<v1::SessionInfo> sessionInfoInFolder(const std::filesystem::path& dir);
// A live session (the counts so far; the losses once it ended). `codec`: the store's default,
// for a session that did not choose one.
v1::SessionInfo sessionInfoOf(const Session& s, store::Codec codec);

// Every counter of kCameraCounterFields into the CameraStatus field of its name.
void setCounters(const CameraCounts& counts, v1::CameraStatus* out);
void setLateness(const LatenessStats& l, v1::Lateness* out);
void setStoreStats(const store::StoreStats& k, bool recording, v1::StoreStatus* out);
// Free space where `path` is (or its nearest existing parent), in GB; -1 when unknown.
double freeGb(const std::filesystem::path& path);

}  // namespace handscan::service
