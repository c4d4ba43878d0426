// `monitor` (Monitor.WatchStatus) and `results watch` (Results.WatchResults): streams until
// Ctrl-C, --count or --duration.
#include <memory>

#include "cli/checks.h"
#include "clients/handscanctl/command_parts.h"
#include "clients/handscanctl/interrupt.h"
#include "clients/handscanctl/json.h"
#include "clients/handscanctl/render.h"
#include "clients/handscanctl/requests.h"

namespace handscan::ctl {
namespace {

// ANSI: cursor home, clear to the end of the line / of the screen, hide/show the cursor.
constexpr const char* kHome = "\x1b[H";
constexpr const char* kClearLine = "\x1b[K";
constexpr const char* kClearBelow = "\x1b[J";
constexpr const char* kHideCursor = "\x1b[?25l";
constexpr const char* kShowCursor = "\x1b[?25h";

struct MonitorArgs {
  double rate_hz = 1;
  uint64_t count = 0;
};

struct ResultsArgs {
  std::vector<std::string> components;
  uint32_t every = 1;
  uint64_t count = 0;
  double duration_s = 0;
};

// The view redrawn in place: each line cut to the terminal's width and cleared to its end,
// no more lines than fit (a scrolling terminal would not redraw in place).
std::string screen(const v1::Status& s, int columns, int rows) {
  const std::string text = monitorScreen(s, columns);
  std::string out = kHome;
  size_t pos = 0;
  int n = 0;
  for (size_t nl; (nl = text.find('\n', pos)) != std::string::npos && n < rows - 1;
       pos = nl + 1, ++n) {
    std::string l = text.substr(pos, nl - pos);
    if (columns > 0 && l.size() > static_cast<size_t>(columns)) {
      size_t cut = static_cast<size_t>(columns);
      while (cut > 0 && (static_cast<unsigned char>(l[cut]) & 0xC0) == 0x80)
        --cut;  // not inside a UTF-8 character
      l.resize(cut);
    }
    out += l + kClearLine + "\n";
  }
  return out + kClearBelow;
}

int monitor(Connection& c, Io& io, const MonitorArgs& a) {
  v1::WatchStatusRequest req;
  req.set_rate_hz(a.rate_hz);
  grpc::ClientContext ctx;
  c.prepare(ctx, 0);
  InterruptGuard guard;
  StreamCanceller canceller(&ctx, 0);
  const bool live = io.out_tty && !c.options().json;
  auto reader = c.monitor().WatchStatus(&ctx, req);
  v1::Status s;
  uint64_t n = 0;
  while (reader->Read(&s)) {
    if (live && n == 0) io.out << kHideCursor << "\x1b[2J";
    if (live)
      io.out << screen(s, io.columns, io.rows);
    else if (c.options().json)
      io.out << toJson(s) << "\n";
    else
      io.out << monitorLine(s);
    io.out.flush();
    if (++n == a.count) {
      ctx.TryCancel();
      break;
    }
  }
  if (live && n > 0) io.out << kShowCursor << std::flush;
  grpc::Status st = reader->Finish();
  if (st.ok() || (a.count > 0 && n >= a.count) || canceller.byInterrupt()) return 0;
  throw RpcError(std::move(st));
}

int watchResults(Connection& c, Io& io, const ResultsArgs& a) {
  const std::vector<v1::Component> components = parseComponents(a.components);
  v1::WatchResultsRequest req;
  for (auto comp : components)
    req.add_components(comp);
  req.set_every(a.every);
  grpc::ClientContext ctx;
  c.prepare(ctx, 0);
  InterruptGuard guard;
  StreamCanceller canceller(&ctx, a.duration_s);
  auto reader = c.results().WatchResults(&ctx, req);
  v1::FrameSetResult r;
  uint64_t n = 0;
  while (reader->Read(&r)) {
    io.out << (c.options().json ? toJson(r) + "\n" : resultLine(r, components)) << std::flush;
    if (a.count > 0 && ++n >= a.count) {
      ctx.TryCancel();
      break;
    }
  }
  grpc::Status st = reader->Finish();
  if (st.ok() || (a.count > 0 && n >= a.count) || canceller.byInterrupt() || canceller.byDuration())
    return 0;
  throw RpcError(std::move(st));
}

}  // namespace

void addWatchCommands(CLI::App& app, Invocation& inv) {
  auto m = std::make_shared<MonitorArgs>();
  CLI::App* mon = addLeaf(
      &app, inv, "monitor",
      "Live view of the rig (full screen on a terminal, else one line per update); Ctrl-C ends it",
      [m](Connection& c, Io& io) { return monitor(c, io, *m); });
  mon->add_option("--rate", m->rate_hz, "Updates per second (at most 50)")
      ->capture_default_str()
      ->check(cli::positive())
      ->check(CLI::Range(0.0, 50.0));
  mon->add_option("--count", m->count, "Stop after N updates (0: until Ctrl-C)")
      ->check(cli::count());

  CLI::App* results = app.add_subcommand("results", "The live stages' results");
  results->require_subcommand(1);
  auto r = std::make_shared<ResultsArgs>();
  CLI::App* watch = addLeaf(
      results, inv, "watch",
      "One line per frame set (seq, outcome, markers, segments, one-shot, latency); Ctrl-C ends it",
      [r](Connection& c, Io& io) { return watchResults(c, io, *r); });
  watch
      ->add_option("--components", r->components,
                   "markers, segments, oneshot, cameras (comma-separated; default the first three)")
      ->delimiter(',')
      ->check(CLI::IsMember({"markers", "segments", "oneshot", "cameras"}));
  watch->add_option("--every", r->every, "Only sets with seq % N == 0")
      ->capture_default_str()
      ->check(CLI::Range(1u, 1000000u));
  watch->add_option("--count", r->count, "Stop after N sets (0: until Ctrl-C)")
      ->check(cli::count());
  watch->add_option("--duration", r->duration_s, "Stop after S seconds")->check(cli::positive());
}

}  // namespace handscan::ctl
