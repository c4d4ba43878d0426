// The human output of each command (compact, aligned), as text ending in a newline. The JSON
// output is the messages themselves (json.h).
#pragma once

#include <string>
#include <vector>

#include "handscan/v1/control.pb.h"
#include "handscan/v1/monitor.pb.h"
#include "handscan/v1/results.pb.h"

namespace handscan::ctl {

std::string renderStatus(const v1::Status& s);
std::string renderRig(const v1::Rig& rig);
std::string renderControl(const v1::ControlHolder& c);
std::string renderSession(const v1::SessionInfo& s);
std::string renderSessionList(const v1::ListSessionsReply& r);
std::string renderSettings(const v1::SetCameraSettingsReply& r);
std::string renderCheck(const v1::CheckReport& r);

// `handscanctl session start --wait`: one line, no newline.
std::string progressLine(const v1::SessionInfo& s);

// `results watch`: one line per set; the components asked for (empty: markers, segments,
// one-shot).
std::string resultLine(const v1::FrameSetResult& r, const std::vector<v1::Component>& components);

// `monitor`: the full screen for a terminal `columns` wide, and the one line per update when
// stdout is not a terminal.
std::string monitorScreen(const v1::Status& s, int columns);
std::string monitorLine(const v1::Status& s);

}  // namespace handscan::ctl
