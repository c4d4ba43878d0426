// `handscanctl ratetest`: the highest trigger rate the daemon holds without losing a frame set.
//
// For each rate from --from to --to in --step increments: a transient session (nothing kept)
// at that rate for --hold seconds with the given stages; its counts once finished, a GetStatus
// near the end of the hold (trigger lateness, stage latency), and GetStatus before and after
// (the cameras' counters and the subscriber drops count from the daemon's start: the step's
// are the difference). A step is zero-drop,
// as in `handscan bench capture` (clients/handscan/bench_command.cpp), when every trigger made
// a complete set (none partial), no camera driver ran out of buffers (underruns), the store
// dropped nothing and, when --stages were given, the stages processed every set (none
// skipped). Without --stages the daemon's own stages run and a set they skip still counts as
// captured. The answer is the highest rate of the unbroken run of zero-drop steps from the
// first; the sweep stops after the first failing step unless --all.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "clients/handscanctl/connection.h"
#include "clients/handscanctl/io.h"

namespace handscan::ctl {

struct RatetestOptions {
  double from_hz = 0, to_hz = 0, step_hz = 0;
  double hold_s = 0;    // each step's session length
  double settle_s = 2;  // pause between steps
  std::vector<std::string> stages;
  bool all = false;     // keep sweeping after a failing step
  double poll_s = 0.5;  // GetSession interval
};

// from, from + step, ... up to `to` (within 1e-9 of a step); throws std::invalid_argument
// naming the option.
std::vector<double> sweepRates(double from_hz, double to_hz, double step_hz);

struct RatetestStep {
  double rate_hz = 0;
  std::string session;
  v1::SessionState state = v1::SESSION_STATE_UNSPECIFIED;
  std::string error;  // the session's, when it failed
  uint64_t triggers = 0, complete = 0, partial = 0, processed = 0, skipped = 0;
  uint64_t store_dropped = 0;
  uint64_t underruns = 0;  // all cameras, during the step
  bool stages_given = false;
  bool have_status = false;  // a GetStatus of this session was read
  v1::Drops drops;  // during the step: camera and subscriber from the statuses, the rest counts
  v1::Lateness lateness;
  std::vector<v1::StageLatency> stages;
};

// A step from its finished session and the statuses read before it started, near the end of
// its hold and after it finished (each null when not read; near_end and after count only
// while they show this session).
RatetestStep makeStep(double rate_hz, bool stages_given, const v1::SessionInfo& done,
                      const v1::Status* before, const v1::Status* near_end,
                      const v1::Status* after);
bool zeroDrop(const RatetestStep& s);
// The slowest stage's p99 (ms), 0 without stages.
double stageLatencyP99Ms(const RatetestStep& s);
// The last rate of the unbroken run of zero-drop steps from the first; 0 when the first fails.
double highestZeroDropHz(const std::vector<RatetestStep>& steps);

std::string stepHeader();
std::string stepLine(const RatetestStep& s);
std::string answerLine(double highest_hz);
nlohmann::ordered_json stepJson(const RatetestStep& s);
// {"steps":[...],"highest_zero_drop_hz":X}
nlohmann::ordered_json ratetestJson(const std::vector<RatetestStep>& steps);

// Runs the sweep; 0 when some rate was zero-drop, 1 when none was. Throws RpcError when a call
// fails (a running session is stopped first on an interrupt).
int runRatetest(Connection& conn, Io& io, const RatetestOptions& options);

}  // namespace handscan::ctl
