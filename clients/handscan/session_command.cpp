// `handscan session list ROOT`, `handscan session repair SESSION` and `handscan session show
// SESSION [--verify]`: thin commands over store's catalogue, store::repairSession and
// store::Recording (docs/session-format.md).
#include "clients/handscan/session_command.h"

#include <tbb/parallel_for.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>

#include "recording/recording.h"
#include "store/catalogue.h"
#include "store/manifest.h"

namespace handscan::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct SessionArgs {
  fs::path session;
  bool json = false;
  bool verify = false;
};

// Progress on stderr: redrawn on a terminal, whole lines (at most 10) in a log.
std::function<void(size_t, size_t)> progressLine(const char* what) {
  const bool tty = ::isatty(STDERR_FILENO);
  auto last = std::make_shared<size_t>(0);
  return [tty, what, last](size_t done, size_t total) {
    if (total == 0) return;
    const size_t tenth = done * 10 / total;
    if (!tty && tenth == *last && done != total) return;
    *last = tenth;
    std::fprintf(stderr, "%s%s: %zu/%zu cameras%s", tty ? "\r" : "", what, done, total,
                 tty ? (done == total ? "\n" : "   ") : "\n");
  };
}

// "session/." as "session".
std::string folderName(const fs::path& p) {
  fs::path n = p.lexically_normal();
  if (!n.has_filename() && n.has_parent_path()) n = n.parent_path();
  return n.string();
}

// The manifest, or an empty one when it is missing or damaged (the Recording's problems say
// which).
store::SessionManifest readManifest(const fs::path& session) {
  try {
    if (auto m = store::SessionManifest::read(session)) return std::move(*m);
  } catch (const store::ManifestError&) {
  }
  return store::SessionManifest();
}

void runRepair(const SessionArgs& a) {
  const store::RepairReport r = store::repairSession(a.session, progressLine("repair: scanning"));
  json j = {{"session", a.session.string()},    {"previous_state", r.previous_state},
            {"committed", r.committed},         {"recovered", r.recovered},
            {"incomplete", r.incomplete},       {"bad_records", r.bad_records},
            {"log_rewritten", r.log_rewritten}, {"problems", r.problems}};
  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("repair: %s (was %s)\n", a.session.c_str(),
              r.previous_state.empty() ? "?" : r.previous_state.c_str());
  std::printf("  %zu sets committed, %zu recovered from the segments, %zu incomplete (left out)\n",
              r.committed, r.recovered, r.incomplete);
  std::printf("  %zu bad records skipped; sets.jsonl %s\n", r.bad_records,
              r.log_rewritten ? "rewritten" : "unchanged");
  for (const auto& p : r.problems)
    std::printf("  problem: %s\n", p.c_str());
}

void runShow(const SessionArgs& a) {
  const store::Recording rec(a.session);
  if (rec.kind() != store::RecordingKind::kSession)
    throw std::invalid_argument(a.session.string() + ": a clip, not a session (clip.yaml)");
  const store::SessionManifest m = readManifest(a.session);
  const store::SessionReader* reader = rec.reader();

  json j;
  j["session"] = a.session.string();
  j["name"] = m.name(a.session.filename().string());
  j["state"] = m.stateName();
  if (m.json().contains("error")) j["error"] = m.json()["error"];
  j["rate_hz"] = rec.rateHz();
  j["store"] = reader != nullptr;
  // Sets: every trigger known, recorded or not and why.
  std::map<std::string, size_t> by_cause;
  json without = json::array();
  size_t recorded = 0, partial = 0;
  for (const auto& s : rec.sets()) {
    if (s.has_frames) {
      ++recorded;
      partial += s.outcome == "partial";
      continue;
    }
    ++by_cause[s.cause];
    without.push_back({{"seq", s.seq}, {"cause", s.cause}});
  }
  j["sets"] = {{"total", rec.sets().size()},  {"recorded", recorded},
               {"recorded_partial", partial}, {"without_frames", rec.sets().size() - recorded},
               {"by_cause", by_cause},        {"list_without_frames", without}};
  std::vector<size_t> records(rec.cameras().size(), 0);
  if (reader) {
    j["codec"] = store::toString(reader->layout().codec);
    json roots = json::array();
    for (size_t r = 0; r < reader->layout().roots.size(); ++r)
      roots.push_back(folderName(reader->layout().rootDir(a.session, static_cast<int>(r))));
    j["roots"] = roots;
    j["segment_bytes"] = reader->layout().segment_bytes;
    for (const auto& s : reader->sets())
      for (const auto& r : s.records)
        if (r.camera >= 0 && static_cast<size_t>(r.camera) < records.size())
          ++records[static_cast<size_t>(r.camera)];
  }
  json cams = json::array();
  for (size_t c = 0; c < rec.cameras().size(); ++c)
    cams.push_back({{"name", rec.cameras()[c]}, {"records", records[c]}});
  j["cameras"] = cams;
  j["problems"] = rec.problems();
  j["contradictions"] = rec.contradictions();

  size_t checked = 0;
  json bad = json::array();
  if (a.verify && reader) {
    const auto& sets = reader->sets();
    const bool tty = ::isatty(STDERR_FILENO);
    const size_t cameras = rec.cameras().size();
    for (size_t i = 0; i < sets.size(); ++i) {
      std::vector<std::string> errors(cameras);
      std::vector<int> read(cameras, 0);
      tbb::parallel_for(size_t{0}, cameras, [&](size_t c) {
        store::StoredFrame f;
        try {
          read[c] = reader->read(sets[i], c, &f);
        } catch (const store::StoreError& e) {
          read[c] = 1;
          errors[c] = e.what();
        }
      });
      for (size_t c = 0; c < cameras; ++c) {
        checked += read[c];
        if (!errors[c].empty())
          bad.push_back({{"seq", sets[i].seq}, {"camera", rec.cameras()[c]}, {"error", errors[c]}});
      }
      // Redrawn on a terminal every 20 sets, a line every 10 % in a log.
      const size_t n = i + 1;
      if (tty ? n % 20 == 0 || n == sets.size()
              : n * 10 / sets.size() != i * 10 / sets.size() || n == sets.size())
        std::fprintf(stderr, "%sverify: %zu/%zu sets read%s", tty ? "\r" : "", n, sets.size(),
                     tty && n < sets.size() ? "   " : "\n");
    }
    j["verify"] = {{"records_read", checked}, {"bad_records", bad.size()}, {"bad", bad}};
  }

  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::printf("session %s: %s%s\n", j["name"].get<std::string>().c_str(),
                j["state"].get<std::string>().c_str(),
                j.contains("error") ? (" (" + j["error"].dump() + ")").c_str() : "");
    std::printf("  %zu sets at %g Hz: %zu recorded (%zu partial), %zu without frames\n",
                rec.sets().size(), rec.rateHz(), recorded, partial, rec.sets().size() - recorded);
    for (const auto& [cause, n] : by_cause) {
      std::string seqs;
      size_t shown = 0;
      for (const auto& s : rec.sets())
        if (!s.has_frames && s.cause == cause && shown++ < 8)
          seqs += (seqs.empty() ? "" : " ") + std::to_string(s.seq);
      std::printf("    %-16s %zu (seq %s%s)\n", cause.c_str(), n, seqs.c_str(),
                  n > 8 ? " ..." : "");
    }
    if (reader) {
      std::printf("  store: codec %s, %zu roots:", j["codec"].get<std::string>().c_str(),
                  j["roots"].size());
      for (const auto& r : j["roots"])
        std::printf(" %s", r.get<std::string>().c_str());
      std::printf("\n  records per camera:");
      for (size_t c = 0; c < rec.cameras().size(); ++c)
        std::printf("%s %s %zu", c % 6 == 0 ? "\n   " : "", rec.cameras()[c].c_str(), records[c]);
      std::printf("\n");
    } else {
      std::printf("  no store (store.json): frames not recorded, or recorded before the store\n");
    }
    for (const auto& p : rec.problems())
      std::printf("  problem: %s\n", p.c_str());
    for (const auto& p : rec.contradictions())
      std::printf("  CONTRADICTION: %s\n", p.c_str());
    if (a.verify && reader) {
      std::printf("  verify: %zu records read, %zu bad\n", checked, bad.size());
      for (const auto& b : bad)
        std::printf("    seq %llu %s: %s\n", b["seq"].get<unsigned long long>(),
                    b["camera"].get<std::string>().c_str(), b["error"].get<std::string>().c_str());
    }
  }
  if (a.verify && (!bad.empty() || !rec.contradictions().empty()))
    throw std::runtime_error("session show --verify: " + std::to_string(bad.size()) +
                             " bad records, " + std::to_string(rec.contradictions().size()) +
                             " contradictions in " + a.session.string());
}

// The sessions under a storage root, as store::sessionFolders finds them (the daemon's own
// list): name, state, sets and who started it; an unreadable manifest is listed with why.
void runList(const fs::path& root, bool json) {
  nlohmann::ordered_json out = nlohmann::ordered_json::array();
  for (const fs::path& folder : store::sessionFolders(root)) {
    nlohmann::ordered_json row{{"name", folder.filename().string()}, {"path", folder.string()}};
    try {
      const auto m = store::SessionManifest::read(folder);
      if (!m) {
        row["error"] = "no manifest.json";
      } else {
        row["state"] = m->stateName();
        row["started_by"] = m->text("started_by");
        if (const nlohmann::json* sets = m->object("frame_sets")) row["frame_sets"] = *sets;
        if (!m->error().empty()) row["session_error"] = m->error();
      }
    } catch (const store::ManifestError& e) {
      row["error"] = e.what();
    }
    out.push_back(std::move(row));
  }
  if (json) {
    std::printf("%s\n", out.dump().c_str());
    return;
  }
  if (out.empty()) std::printf("no sessions under %s\n", (root / "sessions").c_str());
  for (const auto& r : out) {
    if (r.contains("error")) {
      std::printf("%-24s  %s\n", r["name"].get<std::string>().c_str(),
                  r["error"].get<std::string>().c_str());
      continue;
    }
    std::string sets;
    if (r.contains("frame_sets"))
      for (const auto& [k, v] : r["frame_sets"].items())
        if (v.is_number()) sets += " " + k + " " + std::to_string(v.get<int64_t>());
    const std::string by = r["started_by"].get<std::string>();
    std::printf("%-24s  %-11s %s%s\n", r["name"].get<std::string>().c_str(),
                r["state"].get<std::string>().c_str(),
                by.empty() ? "" : (" started by " + by).c_str(), sets.c_str());
  }
}

}  // namespace

void addSessionCommand(CLI::App& app) {
  CLI::App* session =
      app.add_subcommand("session", "Recorded sessions: what they hold, and repair after a crash");
  session->require_subcommand(1);

  auto l = std::make_shared<SessionArgs>();
  CLI::App* list = session->add_subcommand(
      "list", "The sessions under a storage root (ROOT/sessions): state, sets, who started them");
  list->add_option("root", l->session, "Storage root (handscand's storage.root)")
      ->required()
      ->check(CLI::ExistingDirectory);
  list->add_flag("--json", l->json, "Print the list as JSON on stdout");
  list->callback([l] { runList(l->session, l->json); });

  auto r = std::make_shared<SessionArgs>();
  CLI::App* repair = session->add_subcommand(
      "repair",
      "Rebuild the set commit log from the segments and mark an unfinished session interrupted");
  repair->add_option("session", r->session, "Session folder")
      ->required()
      ->check(CLI::ExistingDirectory);
  repair->add_flag("--json", r->json, "Print the report as JSON on stdout");
  repair->callback([r] { runRepair(*r); });

  auto s = std::make_shared<SessionArgs>();
  CLI::App* show = session->add_subcommand(
      "show", "Sets recorded and dropped by cause, records per camera, codec, roots, problems");
  show->add_option("session", s->session, "Session folder")
      ->required()
      ->check(CLI::ExistingDirectory);
  show->add_flag("--verify", s->verify,
                 "Read every record and check its CRCs; bad records are listed (exit status 1)");
  show->add_flag("--json", s->json, "Print the report as JSON on stdout");
  show->callback([s] { runShow(*s); });
}

}  // namespace handscan::cli
