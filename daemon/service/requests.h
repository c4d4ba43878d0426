// What the control calls accept, and what they mean, as pure functions: a request is checked
// field by field and mapped to the daemon's own terms before anything is locked or changed, so
// that a refused call changes nothing. No rig, no session, no lock here (requests_test.cpp
// tests them alone); RigController applies what they return.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "daemon/daemon_config.h"
#include "daemon/service/preflight.h"
#include "daemon/session.h"
#include "handscan/v1/control.pb.h"
#include "handscan/v1/results.pb.h"

namespace handscan::service {

// The gRPC status a refused call maps to.
enum class ErrorCode {
  kInvalidArgument,
  kFailedPrecondition,
  kAlreadyExists,
  kNotFound,
  kResourceExhausted,
  kInternal,
};

class ServiceError : public std::runtime_error {
 public:
  ServiceError(ErrorCode code, const std::string& what) : std::runtime_error(what), code_(code) {}
  ErrorCode code() const { return code_; }

 private:
  ErrorCode code_;
};

// Throws kInvalidArgument "<field>: <what>".
[[noreturn]] void invalid(const std::string& field, const std::string& what);

// StartSession's request as a session: every field checked (the first bad one named, with its
// value), a duration at a rate made a trigger count. `who` becomes started_by.
SessionSpec sessionSpecOf(const v1::StartSessionRequest& request, const std::string& who);

// Trigger: at most 100 pulses per call. Returns the pulses to send (0 asks for 1).
uint32_t triggerCountOf(const v1::TriggerRequest& request);

// SetTriggerRate: 0.01..1000 Hz, or 0 for manual triggers only.
void checkTriggerRate(double rate_hz);

// The rig's camera named `name`, or numbered so (an index into `names`); throws naming `field`.
int cameraIndexOf(const std::vector<std::string>& names, const std::string& name,
                  const std::string& field);

// SetCameraSettings: which cameras (by role or by name, each once, in the request's order) and
// what each becomes.
struct CameraSettingsChange {
  std::vector<int> cameras;  // indices into the rig's cameras
  CameraConfig apply(const CameraConfig& current) const;
  v1::SetCameraSettingsRequest request;
};
CameraSettingsChange cameraSettingsOf(const v1::SetCameraSettingsRequest& request,
                                      const std::vector<CameraEntry>& cameras);

// Check: the self-test's options (rate 1..1000 Hz or 0 for 30, at most 100 triggers within
// 30 s, a duration 0..604800 s or 0 for 60).
PreflightOptions preflightOf(const v1::CheckRequest& request);

// GetPreview: the JPEG quality to use (1..100, 0 for 85); checks max_width (16..16384, or 0).
int previewQualityOf(const v1::GetPreviewRequest& request);

// The camera role in the API's terms.
v1::CameraRole roleOf(CameraRole role);

}  // namespace handscan::service
