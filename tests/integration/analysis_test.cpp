// `handscan analyze` end to end on a small simulated survey clip: through `handscan process`
// and from the truth, the files a user opens, the pose parameters against an independent
// computation from the truth markers (Eigen's umeyama), a range run with an earlier run's
// shapes equal to the whole run's columns, and the errors a user meets.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "core/hand_model.h"
#include "core/mesh.h"
#include "core/npy.h"
#include "processing/analysis/point_triangle.h"
#include "processing/analysis/study.h"
#include "tests/support/run_command.h"
#include "tests/support/shared_inputs.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;

using testing::Printed;
using testing::readAll;
using testing::run;

const std::string kTool = HANDSCAN_PATH;

// The header of a 2-D .npy: its shape and dtype.
std::pair<std::string, std::pair<size_t, size_t>> npyShape(const fs::path& p) {
  const std::string s = readAll(p).substr(0, 256);
  const auto d = s.find("'descr': '") + 10;
  const auto sh = s.find("'shape': (") + 10;
  size_t a = 0, b = 0;
  std::sscanf(s.c_str() + sh, "%zu, %zu", &a, &b);
  return {s.substr(d, s.find('\'', d) - d), {a, b}};
}

// The clip, its processed recording and its truth analysis are made once per ctest run (the
// Analyze.Inputs fixture) and only read; what a test writes goes to its own `root`.
class Analyze : public ::testing::Test {
 protected:
  static fs::path root, clip, processed, truth;
  static void SetUpTestSuite() {
    root = testing::emptyPidDir("analysis_test");
    inputs.prepare([](const fs::path& dir) {
      const Printed g =
          run(kTool + " sim generate --out " + (dir / "clip").string() +
              " --poses 6 --width 800 --height 600 --detail 1 --motion survey --preset ideal");
      ASSERT_EQ(g.status, 0) << g.err;
      const Printed p = run(kTool + " process " + (dir / "clip").string() + " --out " +
                            (dir / "processed").string());
      ASSERT_EQ(p.status, 0) << p.err;
      const Printed t = run(kTool + " analyze " + (dir / "clip").string() + " --from-truth --out " +
                            (dir / "truth").string() + " --json");
      ASSERT_EQ(t.status, 0) << t.err;
    });
    clip = inputs.dir() / "clip";
    processed = inputs.dir() / "processed";
    truth = inputs.dir() / "truth";
  }
  static void TearDownTestSuite() { fs::remove_all(root); }
  static testing::SharedInputs inputs;
};
testing::SharedInputs Analyze::inputs("analysis_test");
fs::path Analyze::root, Analyze::clip, Analyze::processed, Analyze::truth;

// The fixture ctest runs first: the inputs every other case reads are complete.
TEST_F(Analyze, Inputs) {
  EXPECT_TRUE(inputs.complete());
  EXPECT_TRUE(fs::exists(clip / "rig.yaml"));
  EXPECT_TRUE(fs::is_directory(processed) && !fs::is_empty(processed));
  EXPECT_TRUE(fs::exists(truth / "summary.json"));
}

TEST_F(Analyze, TheMeasuredRunWritesEveryFileWithConsistentShapes) {
  const fs::path out = root / "measured";
  const Printed r = run(kTool + " analyze " + processed.string() + " --out " + out.string() +
                        " --json --no-report");
  ASSERT_EQ(r.status, 0) << r.err;
  const json j = json::parse(r.out);  // stdout holds the JSON and nothing else
  const size_t points = j["points"].get<size_t>();
  EXPECT_GT(points, 1000u);
  EXPECT_EQ(j["pose_count"].get<size_t>(), 6u);
  EXPECT_TRUE(j.contains("truth")) << "a processed clip is judged against its truth";
  // Measured, the one-sided deformation follows the truth's where 100 values deform (r 0.56–0.95,
  // MAE 0.09–0.33 mm here, where the paper's unsigned distance from the carved shape gives
  // r −0.76 to 0.75).
  for (const auto& seg : j["truth"]["segments"]) {
    const json& o = seg["one_sided"];
    std::printf("%-3s measured one-sided: %5zu values r %.3f MAE %.3f mm (the paper's r %.3f)\n",
                seg["segment"].get<std::string>().c_str(), o["values"].get<size_t>(),
                o["correlation"].get<double>(), o["mae_mm"].get<double>(),
                o["paper_correlation"].get<double>());
    if (o["values"].get<size_t>() < 100) continue;
    EXPECT_GT(o["correlation"].get<double>(), 0.5) << seg["segment"];
    EXPECT_LT(o["mae_mm"].get<double>(), 0.35) << seg["segment"];
  }
  const auto [descr, shape] = npyShape(out / "deformation.npy");
  EXPECT_EQ(descr, "<f4");
  EXPECT_EQ(shape, std::make_pair(points, size_t(6)));
  EXPECT_EQ(npyShape(out / "deformation_feature.npy").first, "|u1");
  for (const char* f : {"deformation_signed.npy", "deformation_one_sided.npy"})
    EXPECT_EQ(npyShape(out / f),
              std::make_pair(std::string("<f4"), std::make_pair(points, size_t(6))))
        << f;
  // One point_stats row per point, one pose_params row per joint and pose.
  const CsvTable stats(out / "point_stats.csv");
  EXPECT_EQ(stats.rows(), points);
  const CsvTable params(out / "pose_params.csv");
  EXPECT_EQ(params.rows(), 6u * 17u);
  for (const auto& s : j["segments"])
    EXPECT_TRUE(fs::exists(out / "segments" / (s["name"].get<std::string>() + ".ply")));
  EXPECT_TRUE(fs::exists(out / "r2.csv"));
  EXPECT_FALSE(fs::exists(out / "report.html"));  // --no-report
}

// `handscan process` scores its fused meshes against the truth's skin: the share of the skin's
// vertices within 1 mm of the fused mesh, here against a brute-force distance to every fused
// triangle (the analysis' own point-triangle distance) on every 97th vertex of each pose.
TEST_F(Analyze, ProcessScoresTheFusedMeshsCompletenessAgainstTheTruthSkin) {
  const json a = json::parse(readAll(processed / "accuracy.json"));
  const json& t = a["oneshot"]["truth"];
  ASSERT_TRUE(t.contains("fused_complete")) << t.dump();
  const double complete = t["fused_complete"], share = t["fused_skin_share"];
  std::printf("fused mesh: %.1f%% of the skin seen lit, %.1f%% of all of it\n", 100 * complete,
              100 * share);
  EXPECT_GT(complete, 0.8) << "the skin the scanners see lit";
  EXPECT_LT(share, complete) << "the whole skin includes what no scanner sees";
  EXPECT_GT(t["fused_seen_vertices"].get<size_t>(), 10000u);
  size_t within = 0, count = 0;
  for (int k = 0; k < 6; ++k) {
    char name[40];
    std::snprintf(name, sizeof name, "pose_%04d.ply", k);
    const TriangleMesh skin = readPly(clip / "truth" / "surface" / name);
    std::snprintf(name, sizeof name, "set_%06d", k);
    const TriangleMesh fused = readPly(processed / "meshes" / name / "fused.ply");
    ASSERT_GT(fused.triangles.size(), 1000u);
    for (size_t i = 0; i < skin.vertices.size(); i += 97) {
      const Eigen::Vector3d p = skin.vertices[i].cast<double>();
      bool near = false;
      for (const auto& tri : fused.triangles) {
        const Eigen::Vector3d a0 = fused.vertices[tri[0]].cast<double>();
        if ((a0 - p).squaredNorm() > 100) continue;  // triangles are far smaller than 10 mm
        if (closestPointOnTriangle(p, a0, fused.vertices[tri[1]].cast<double>(),
                                   fused.vertices[tri[2]].cast<double>())
                .distance <= 1.0) {
          near = true;
          break;
        }
      }
      within += near;
      ++count;
    }
  }
  const double brute = static_cast<double>(within) / static_cast<double>(count);
  std::printf("brute force: %.1f%% of %zu skin vertices within 1 mm\n", 100 * brute, count);
  EXPECT_NEAR(share, brute,
              4 * std::sqrt(brute * (1 - brute) / static_cast<double>(count)) + 0.005);
}

TEST_F(Analyze, TheTruthRunDrawsTheReport) {
  for (const char* f : {"fig9.png", "fig10.png", "fig11.png", "report.html", "summary.json"})
    EXPECT_TRUE(fs::exists(truth / f)) << f;
  const json s = json::parse(readAll(truth / "summary.json"));
  EXPECT_TRUE(s["from_truth"].get<bool>());
  // The rigid middle of the segments, from the truth: well under a tenth of a millimetre.
  EXPECT_LT(s["truth"]["rigid_p95_mm_no_boundary_worst_segment"].get<double>(), 0.2);
  // The truth's own distance from each shape point to the skin, along the point's normal,
  // against what the truth run measured from the truth's depth maps (the same skin where the
  // projector lights it, meshed): within a tenth of a millimetre on average, in every segment
  // with 100 values. (Pearson's r is printed only: most values are near 0, where it is noise.)
  for (const auto& seg : s["truth"]["segments"]) {
    const json &d = seg["distance"], &o = seg["one_sided"];
    const std::string name = seg["segment"].get<std::string>();
    std::printf(
        "%-3s distance: %5zu values r %.3f MAE %.3f mm, skin inside %.0f %%; one-sided: "
        "%4zu points %5zu values r %.3f MAE %.3f mm\n",
        name.c_str(), d["values"].get<size_t>(), d["correlation"].get<double>(),
        d["mae_mm"].get<double>(), 100 * d["skin_inside_share"].get<double>(),
        o["points"].get<size_t>(), o["values"].get<size_t>(), o["correlation"].get<double>(),
        o["mae_mm"].get<double>());
    if (d["values"].get<size_t>() >= 100) {
      EXPECT_LT(d["mae_mm"].get<double>(), 0.1) << name;
    }
    // The one-sided deformation from the truth's depths recovers the truth's one-sided
    // deformation (r 0.95–1.00, MAE 0.02–0.15 mm here where 50 values deform: the default
    // smoothing over 2 mm blurs the wrist's bulge on P1 by 0.15 mm; over 1 mm 0.016–0.066 mm).
    if (o["values"].get<size_t>() < 50) continue;
    EXPECT_GT(o["correlation"].get<double>(), 0.9) << name;
    EXPECT_LT(o["mae_mm"].get<double>(), 0.2) << name;
  }
}

TEST_F(Analyze, PoseParametersEqualAnIndependentComputationFromTheTruthMarkers) {
  const HandModel model = HandModel::load(clip / "hand.yaml");
  const auto& segs = model.segments();
  // Truth markers: (pose, segment) → the segment's markers in model order.
  std::map<std::pair<int, int>, Eigen::Matrix3Xd> markers;
  const CsvTable m(clip / "truth" / "markers.csv");
  std::map<std::pair<int, int>, std::vector<Eigen::Vector3d>> rows;
  for (size_t r = 0; r < m.rows(); ++r) {
    const int k = model.segmentIndex(m.cell(r, m.column("segment")));
    rows[{static_cast<int>(m.number(r, m.column("pose"))), k}].push_back(
        {m.number(r, m.column("x")), m.number(r, m.column("y")), m.number(r, m.column("z"))});
  }
  for (auto& [key, v] : rows) {
    ASSERT_EQ(v.size(), segs[key.second].markers.size()) << "markers.csv lists them in model order";
    Eigen::Matrix3Xd x(3, static_cast<Eigen::Index>(v.size()));
    for (size_t i = 0; i < v.size(); ++i)
      x.col(static_cast<Eigen::Index>(i)) = v[i];
    markers[key] = x;
  }
  const CsvTable p(truth / "pose_params.csv");
  size_t checked = 0;
  double worst = 0;
  for (size_t r = 0; r < p.rows(); ++r) {
    const int pose = static_cast<int>(p.number(r, p.column("pose")));
    const int child = model.segmentIndex(p.cell(r, p.column("joint")));
    const int parent = segs[child].parent;
    ASSERT_FALSE(p.empty(r, p.column("qw"))) << "truth markers are all there";
    // Eq. 2: the parent's markers onto their reference; eq. 1: the child carried along; eq. 3.
    const Eigen::Matrix4d M = Eigen::umeyama(markers[{pose, parent}], markers[{0, parent}], false);
    const Eigen::Matrix3Xd y =
        (M.topLeftCorner<3, 3>() * markers[{pose, child}]).colwise() + M.topRightCorner<3, 1>();
    const Eigen::Matrix4d Q = Eigen::umeyama(y, markers[{0, child}], false);
    Eigen::Quaterniond q(Eigen::Matrix3d(Q.topLeftCorner<3, 3>()));
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    const double got[7] = {p.number(r, p.column("qw")), p.number(r, p.column("qx")),
                           p.number(r, p.column("qy")), p.number(r, p.column("qz")),
                           p.number(r, p.column("tx")), p.number(r, p.column("ty")),
                           p.number(r, p.column("tz"))};
    const double want[7] = {q.w(), q.x(), q.y(), q.z(), Q(0, 3), Q(1, 3), Q(2, 3)};
    for (int c = 0; c < 7; ++c)
      worst = std::max(worst, std::abs(got[c] - want[c]));
    ++checked;
  }
  EXPECT_EQ(checked, 6u * 17u);
  EXPECT_LT(worst, 1e-6);
}

TEST_F(Analyze, RangesWithEarlierShapesMergeIntoTheWholeRun) {
  const fs::path part = root / "part";
  const Printed r = run(kTool + " analyze " + clip.string() + " --from-truth --shapes " +
                        truth.string() + " --poses 2:5 --out " + part.string() + " --no-report");
  ASSERT_EQ(r.status, 0) << r.err;
  const FloatImage whole = readNpy(truth / "deformation.npy");
  const FloatImage range = readNpy(part / "deformation.npy");
  ASSERT_EQ(range.rows, whole.rows);
  ASSERT_EQ(range.cols, 3);
  size_t values = 0;
  for (int i = 0; i < whole.rows; ++i)
    for (int j = 0; j < 3; ++j) {
      const float a = whole.at(i, j + 2), b = range.at(i, j);
      ASSERT_EQ(std::isnan(a), std::isnan(b)) << "point " << i << " pose " << j + 2;
      if (!std::isnan(a)) {
        ASSERT_FLOAT_EQ(a, b);
        ++values;
      }
    }
  EXPECT_GT(values, 1000u);
  // The three ranges of a batch run, merged: the whole run again.
  for (const char* r : {"0:2", "5:6"}) {
    const Printed p = run(kTool + " analyze " + clip.string() + " --from-truth --shapes " +
                          truth.string() + " --poses " + r + " --out " +
                          (root / (std::string("part") + r[0])).string() + " --no-report");
    ASSERT_EQ(p.status, 0) << p.err;
  }
  const fs::path merged = root / "merged";
  const Printed m =
      run(kTool + " analyze merge " + (root / "part5").string() + " " + part.string() + " " +
          (root / "part0").string() + " --out " + merged.string() + " --no-report --json");
  ASSERT_EQ(m.status, 0) << m.err;
  const FloatImage joined = readNpy(merged / "deformation.npy");
  ASSERT_EQ(joined.cols, whole.cols);
  for (size_t i = 0; i < whole.data.size(); ++i)
    ASSERT_TRUE(whole.data[i] == joined.data[i] ||
                (std::isnan(whole.data[i]) && std::isnan(joined.data[i])))
        << i;
  EXPECT_EQ(readAll(merged / "point_stats.csv"), readAll(truth / "point_stats.csv"));
  EXPECT_EQ(readAll(merged / "pose_params.csv"), readAll(truth / "pose_params.csv"));
  // Ranges with a gap are refused.
  const Printed gap = run(kTool + " analyze merge " + (root / "part0").string() + " " +
                          (root / "part5").string() + " --out " + (root / "x").string());
  EXPECT_EQ(gap.status, 2);
  EXPECT_THAT(gap.err, HasSubstr("starts at pose 5 (expected 2"));
  // And compare says the merged run is the whole run.
  const Printed c =
      run(kTool + " analyze compare " + truth.string() + " " + merged.string() + " --json");
  ASSERT_EQ(c.status, 0) << c.err;
  const json cj = json::parse(c.out);
  EXPECT_EQ(cj["chamfer_mm"].get<double>(), 0.0);
  EXPECT_EQ(cj["mae_mm"].get<double>(), 0.0);
  EXPECT_GT(cj["values"].get<size_t>(), 1000u);
}

// `cmake --install` puts the package beside the programs, and the installed tool draws its
// report from there (not from this source tree), with no PYTHONPATH.
TEST_F(Analyze, TheInstalledToolDrawsItsReportFromTheInstalledPackage) {
  const fs::path prefix = root / "prefix";
  const Printed i = run(std::string(HANDSCAN_CMAKE) + " --install " + HANDSCAN_BUILD_DIR +
                        " --prefix " + prefix.string());
  ASSERT_EQ(i.status, 0) << i.err;
  ASSERT_TRUE(fs::exists(prefix / "share/handscan/python/handscan/analysis_report.py"));
  EXPECT_TRUE(fs::exists(prefix / "share/handscan/python/handscan/v1/rig_pb2.py"))
      << "the gRPC stubs go with the package";
  const std::string tool = "env -u PYTHONPATH " + (prefix / "bin" / "handscan").string();
  for (const char* r : {"0:3", "3:6"}) {
    const Printed p = run(tool + " analyze " + clip.string() + " --from-truth --shapes " +
                          truth.string() + " --poses " + r + " --out " +
                          (root / (std::string("inst") + r[0])).string() + " --no-report");
    ASSERT_EQ(p.status, 0) << p.err;
  }
  const Printed m =
      run(tool + " analyze merge " + (root / "inst0").string() + " " + (root / "inst3").string() +
          " --out " + (root / "inst").string() + " --json");
  ASSERT_EQ(m.status, 0) << m.err;
  EXPECT_EQ(json::parse(m.out).at("report_package").get<std::string>(),
            (prefix / "share/handscan/python").string());
  EXPECT_TRUE(fs::exists(root / "inst" / "report.html"));
}

// The report is drawn by Debian's python3 with its numpy and matplotlib whatever python3 comes
// first on PATH: with a bare "python3" for its argv[0], Python took its prefix from a venv's (or
// pyenv's) python3 found on PATH, and the report failed with "No module named 'numpy'".
TEST_F(Analyze, TheReportIsDrawnWithDebiansPythonWhenAVenvComesFirstOnPath) {
  const fs::path venv = root / "venv";
  const Printed v = run("/usr/bin/python3 -m venv --without-pip " + venv.string());
  if (v.status != 0) GTEST_SKIP() << "no venv here (python3-venv): " << v.err;
  const fs::path out = root / "venv_report";
  const Printed r = run("env PATH=" + (venv / "bin").string() + ":/usr/bin:/bin " + kTool +
                        " analyze " + clip.string() + " --from-truth --shapes " + truth.string() +
                        " --poses 0:2 --out " + out.string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::exists(out / "report.html"));
}

TEST_F(Analyze, BadInputGetsOneClearMessageAndExitStatus2) {
  struct Case {
    std::string args, message;
  };
  const Case cases[] = {
      {clip.string() + " --out " + (root / "x").string(), "is a clip: run `handscan process`"},
      {processed.string() + " --out " + (root / "x").string() + " --poses 4:2",
       "--poses: expected A:B with A < B (got '4:2')"},
      {processed.string() + " --out " + (root / "x").string() + " --poses 0:99",
       "--poses: 0:99 is not a range of the study's 6 poses"},
      {processed.string() + " --out " + truth.string(), "--out"},
      {(root / "nothing").string() + " --out " + (root / "x").string(), "INPUT"},
  };
  for (const Case& c : cases) {
    const Printed r = run(kTool + " analyze " + c.args + " --no-report");
    EXPECT_EQ(r.status, 2) << c.args << "\n" << r.err;
    EXPECT_THAT(r.err, HasSubstr(c.message)) << c.args;
    EXPECT_FALSE(fs::exists(root / "x")) << "nothing written for " << c.args;
  }
}

}  // namespace
}  // namespace handscan
