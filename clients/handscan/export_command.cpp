// `handscan export CLIP|SESSION --frames png --out DIR`: the frames of a recording as PNG files,
// DIR/set_NNNNNN/<camera>.png, exactly as captured (a Bayer mosaic as an 8-bit grey image, RGB8
// in colour), through store::Recording. DIR appears only when complete (PartialFolder).
#include "clients/handscan/export_command.h"

#include <tbb/parallel_for.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "clients/handscan/set_count.h"
#include "core/partial_folder.h"
#include "recording/recording.h"

namespace handscan::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct ExportArgs {
  fs::path input;
  fs::path out;
  std::string frames;
  int sets = 0;  // 0: all
  bool force = false;
  bool json = false;
};

void runExport(const ExportArgs& a) {
  if (a.frames != "png")
    throw CLI::ValidationError("--frames", "expected png (got '" + a.frames + "')");
  const auto t0 = std::chrono::steady_clock::now();
  const store::Recording rec(a.input);
  size_t with_frames = 0;
  const std::vector<store::RecordingSet> sets =
      rec.firstSets(static_cast<size_t>(a.sets), &with_frames);

  if (with_frames == 0)
    throw std::runtime_error(a.input.string() + ": no set has frames (" +
                             std::to_string(sets.size()) +
                             " sets without; see handscan session show)");
  PartialFolder folder(a.out, a.force);  // refuses an existing --out unless --force
  const bool tty = ::isatty(STDERR_FILENO);
  json without = json::array();
  std::vector<std::string> problems = rec.problems();
  const size_t opening_problems = problems.size();  // the rest: frames that could not be read
  size_t done = 0, frames = 0, missing = 0;
  uint64_t bytes = 0;
  auto last_line = std::chrono::steady_clock::now() - std::chrono::seconds(10);
  for (const auto& set : sets) {
    if (!set.has_frames) {
      cli::noteSetWithoutFrames("export", set.seq, set.cause, tty, without);
      continue;
    }
    const std::vector<cv::Mat> imgs = rec.images(set, &problems);
    const fs::path dir = folder.path() / store::setDirName(set.seq);
    fs::create_directories(dir);
    std::vector<uint64_t> sizes(imgs.size(), 0);
    std::vector<std::string> failed(imgs.size());
    tbb::parallel_for(size_t{0}, imgs.size(), [&](size_t c) {
      if (imgs[c].empty()) return;
      const fs::path f = dir / (rec.cameras()[c] + ".png");
      if (!cv::imwrite(f.string(), imgs[c], {cv::IMWRITE_PNG_COMPRESSION, 1}))
        failed[c] = f.string() + ": cannot write";
      else
        sizes[c] = fs::file_size(f);
    });
    for (size_t c = 0; c < imgs.size(); ++c) {
      if (!failed[c].empty()) throw std::runtime_error(failed[c]);
      frames += !imgs[c].empty();
      missing += imgs[c].empty();
      bytes += sizes[c];
    }
    ++done;
    // On a terminal the line is redrawn; in a log, a line a second and the last.
    const auto now = std::chrono::steady_clock::now();
    if (tty || done == with_frames || now - last_line >= std::chrono::seconds(1)) {
      std::fprintf(stderr, "%sexport: set %llu (%zu/%zu), %zu frames%s", tty ? "\r" : "",
                   static_cast<unsigned long long>(set.seq), done, with_frames, frames,
                   tty ? "   " : "\n");
      last_line = now;
    }
  }
  if (tty && done > 0) std::fprintf(stderr, "\n");
  for (const auto& p : problems)
    std::fprintf(stderr, "export: %s\n", p.c_str());
  const std::vector<std::string> incomplete =
      store::incompleteness(rec, sets, problems.size() - opening_problems);

  json j;
  j["input"] = a.input.string();
  j["recording"] = store::toString(rec.kind());
  j["output"] = a.out.string();
  j["layout"] = "set_NNNNNN/<camera>.png";
  j["sets_exported"] = done;
  j["frames"] = frames;
  j["cameras_missing"] = missing;  // in exported sets: cameras without a frame
  j["bytes"] = bytes;
  j["sets_without_frames"] = without;
  j["problems"] = problems;
  j["incomplete"] = incomplete;
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  {
    std::ofstream f(folder.path() / "export.json");
    f << j.dump(2) << "\n";
    if (!f) throw std::runtime_error((folder.path() / "export.json").string() + ": cannot write");
  }
  folder.commit();
  if (a.json) {
    std::printf("%s\n", j.dump(2).c_str());
    throwIfIncomplete("export", a.input, incomplete);
    return;
  }
  std::printf("export: %zu sets, %zu frames (%.1f MB) -> %s/set_NNNNNN/<camera>.png in %.1f s\n",
              done, frames, bytes / 1e6, a.out.c_str(), j["seconds"].get<double>());
  if (!without.empty())
    std::printf("  %zu set%s without frames (listed on stderr and in export.json)\n",
                without.size(), without.size() == 1 ? "" : "s");
  if (missing) std::printf("  %zu camera frames missing from exported sets\n", missing);
  throwIfIncomplete("export", a.input, incomplete);
}

}  // namespace

void addExportCommand(CLI::App& app) {
  auto a = std::make_shared<ExportArgs>();
  CLI::App* cmd = app.add_subcommand(
      "export", "Write a recording's frames as files: DIR/set_NNNNNN/<camera>.png, as captured");
  cmd->add_option("input", a->input, "Session folder or clip folder")
      ->required()
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--frames", a->frames, "Image format: png")->required();
  cmd->add_option("--out", a->out, "Output folder (must not exist unless --force)")->required();
  cmd->add_flag("--force", a->force, "Replace an existing --out once the export is complete");
  cmd->add_option("--sets", a->sets, "Export only the first N sets in seq order (0: all)")
      ->capture_default_str()
      ->check(setCount());
  cmd->add_flag("--json", a->json, "Print one JSON summary on stdout and nothing else");
  cmd->callback([a] { runExport(*a); });
}

}  // namespace handscan::cli
