// writeAnalysis: the output folder of `handscan analyze` (docs/analysis.md "Outputs").
#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>

#include "core/partial_folder.h"
#include "processing/analysis/analysis.h"

namespace handscan {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::ofstream openText(const fs::path& path) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error(path.string() + ": cannot write");
  return f;
}

// 0 mm blue → 4.3 mm and beyond red, through cyan, green and yellow (the paper's Fig. 10).
void colourOf(float mm, uint8_t rgb[3]) {
  if (!std::isfinite(mm)) {
    rgb[0] = rgb[1] = rgb[2] = 128;
    return;
  }
  const double t = std::clamp(mm / 4.3, 0.0, 1.0);
  auto ramp = [](double x) {
    return static_cast<uint8_t>(std::lround(255 * std::clamp(x, 0.0, 1.0)));
  };
  rgb[0] = ramp(1.5 - std::abs(4 * t - 3));
  rgb[1] = ramp(1.5 - std::abs(4 * t - 2));
  rgb[2] = ramp(1.5 - std::abs(4 * t - 1));
}

void writeColourPly(const fs::path& path, const std::vector<Eigen::Vector3f>& points,
                    const std::vector<float>& mm) {
  std::ofstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path.string() + ": cannot write");
  f << "ply\nformat binary_little_endian 1.0\ncomment handscan analyze: deformation of one pose, "
       "0 mm blue to 4.3 mm red, grey without a value; world mm\n";
  f << "element vertex " << points.size() << "\n";
  f << "property float x\nproperty float y\nproperty float z\nproperty float deformation_mm\n"
       "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  std::vector<char> buf(points.size() * 19);
  char* p = buf.data();
  for (size_t i = 0; i < points.size(); ++i) {
    std::memcpy(p, points[i].data(), 12);
    std::memcpy(p + 12, &mm[i], 4);
    uint8_t rgb[3];
    colourOf(mm[i], rgb);
    std::memcpy(p + 16, rgb, 3);
    p += 19;
  }
  f.write(buf.data(), static_cast<std::streamsize>(buf.size()));
  if (!f) throw std::runtime_error(path.string() + ": write failed");
}

json optionalNumber(const std::optional<double>& v) {
  return v ? json(*v) : json(nullptr);
}

}  // namespace

void writeAnalysis(const Analysis& a, const Study& study, const fs::path& dir, bool force,
                   const json& summary) {
  writeAnalysis(a, study.model, &study.poses.at(a.colour_pose), {}, dir, force, summary);
}

void writeAnalysis(const Analysis& a, const HandModel& model, const StudyPose* colour,
                   const fs::path& colour_from, const fs::path& dir, bool force,
                   const json& summary) {
  PartialFolder folder(dir, force);
  const fs::path out = folder.path();
  const size_t n = a.poses();
  fs::create_directories(out / "segments");
  model.save(out / "hand.yaml");  // names the segments and joints for merge and for readers
  // Shapes, segment frame.
  for (size_t k = 0; k < a.shapes.size(); ++k) {
    const SegmentShape& s = a.shapes[k];
    TriangleMesh m;
    m.vertices = s.points;
    std::vector<VertexScalar> sc{{"nx", {}}, {"ny", {}}, {"nz", {}}, {"support", {}}};
    for (size_t i = 0; i < s.points.size(); ++i) {
      for (int c = 0; c < 3; ++c)
        sc[c].values.push_back(s.normals[i][c]);
      sc[3].values.push_back(s.support[i]);
    }
    writePly(out / "segments" / (s.name + ".ply"), m, sc);
  }
  {
    std::ofstream f = openText(out / "points.csv");
    f << "point,segment,x,y,z,nx,ny,nz\n";
    for (size_t k = 0; k < a.shapes.size(); ++k)
      for (size_t i = 0; i < a.shapes[k].points.size(); ++i) {
        const auto& p = a.shapes[k].points[i];
        const auto& q = a.shapes[k].normals[i];
        f << a.first_point[k] + i << ',' << a.shapes[k].name << ',' << p.x() << ',' << p.y() << ','
          << p.z() << ',' << q.x() << ',' << q.y() << ',' << q.z() << '\n';
      }
  }
  writeNpyArray(out / "deformation.npy", "<f4", a.points, n, a.deformation.data(), 4);
  writeNpyArray(out / "deformation_feature.npy", "|u1", a.points, n, a.feature.data(), 1);
  if (a.hasSigned()) {
    writeNpyArray(out / "deformation_signed.npy", "<f4", a.points, n, a.signed_deformation.data(),
                  4);
    if (a.one_sided.size() == a.signed_deformation.size())  // computeStatistics ran
      writeNpyArray(out / "deformation_one_sided.npy", "<f4", a.points, n, a.one_sided.data(), 4);
  }
  {
    std::ofstream f = openText(out / "point_stats.csv");
    f << "point,segment,mean_mm,var_mm2,count,mean_with_boundary_mm,var_with_boundary_mm2,"
         "count_with_boundary\n";
    for (size_t p = 0; p < a.points; ++p) {
      const PointStats& s = a.stats[p];
      f << p << ',' << a.segment_names[a.segmentOf(p)] << ',';
      if (s.count)
        f << s.mean_mm << ',' << s.var_mm2;
      else
        f << ',';
      f << ',' << s.count << ',';
      if (s.count_with_boundary)
        f << s.mean_with_boundary_mm << ',' << s.var_with_boundary_mm2;
      else
        f << ',';
      f << ',' << s.count_with_boundary << '\n';
    }
  }
  {
    std::ofstream f = openText(out / "pose_params.csv");
    f.precision(12);
    f << "pose,joint,qw,qx,qy,qz,tx,ty,tz\n";
    for (size_t j = 0; j < n; ++j)
      for (const JointPose& jp : a.joints[j]) {
        f << a.first_pose + j << ',' << a.segment_names[jp.child];
        if (jp.valid)
          f << ',' << jp.q.w() << ',' << jp.q.x() << ',' << jp.q.y() << ',' << jp.q.z() << ','
            << jp.t.x() << ',' << jp.t.y() << ',' << jp.t.z() << '\n';
        else
          f << ",,,,,,,\n";
      }
  }
  {
    std::ofstream f = openText(out / "r2.csv");
    f << "segment,joints,points,r2_cv,r2_mean_share\n";
    for (const SegmentR2& r : a.r2) {
      std::string joints;
      for (int j : r.joints)
        joints += (joints.empty() ? "" : " ") + a.segment_names[j];
      f << a.segment_names[r.segment] << ',' << joints << ',' << r.points << ',';
      if (r.r2_cv) f << *r.r2_cv;
      f << ',';
      if (r.r2_mean_share) f << *r.r2_mean_share;
      f << '\n';
    }
  }
  // One pose in colour, world coordinates.
  char name[64];
  std::snprintf(name, sizeof name, "pose_%04zu_colour.ply", a.colour_pose);
  if (!colour) {
    fs::copy_file(colour_from / name, out / name);
  } else {
    const size_t j = a.colour_pose - a.first_pose;
    const StudyPose& pose = *colour;
    std::vector<Eigen::Vector3f> pts;
    std::vector<float> mm;
    for (size_t k = 0; k < a.shapes.size(); ++k) {
      if (!pose.world_from_segment[k]) continue;
      const Eigen::Isometry3f T = pose.world_from_segment[k]->cast<float>();
      for (size_t i = 0; i < a.shapes[k].points.size(); ++i) {
        pts.push_back(T * a.shapes[k].points[i]);
        const size_t p = a.first_point[k] + i;
        mm.push_back(a.counted(p, j) ? a.value(p, j) : std::nanf(""));
      }
    }
    writeColourPly(out / name, pts, mm);
  }
  openText(out / "summary.json") << summary.dump(2) << "\n";
  folder.commit();
}

std::vector<SegmentShape> readShapes(const fs::path& dir, const HandModel& model) {
  std::vector<SegmentShape> out;
  for (const auto& seg : model.segments()) {
    const fs::path p = dir / "segments" / (seg.name + ".ply");
    if (!fs::exists(p)) throw StudyError(p.string() + ": missing (--shapes needs every segment)");
    SegmentShape s;
    s.name = seg.name;
    std::vector<std::vector<float>> props;
    try {
      s.points = readPly(p, {"nx", "ny", "nz", "support"}, &props).vertices;
    } catch (const std::exception& e) {
      throw StudyError(e.what());
    }
    for (size_t i = 0; i < s.points.size(); ++i) {
      s.normals.emplace_back(props[0][i], props[1][i], props[2][i]);
      s.support.push_back(static_cast<uint16_t>(props[3][i]));
    }
    s.candidates = s.points.size();
    out.push_back(std::move(s));
  }
  // The carving's counts, from the run that carved them.
  if (std::ifstream f(dir / "summary.json"); f) {
    try {
      const json j = json::parse(f);
      for (size_t k = 0; k < out.size() && k < j.at("segments").size(); ++k) {
        const json& js = j["segments"][k];
        out[k].candidates = js.value("candidates", out[k].candidates);
        out[k].carved = js.value("carved", size_t(0));
        out[k].observations = js.value("observations", size_t(0));
      }
    } catch (const json::exception& e) {
      throw StudyError((dir / "summary.json").string() + ": " + e.what());
    }
  }
  return out;
}

namespace {

std::vector<uint8_t> readNpyU8(const fs::path& path, size_t rows, size_t cols) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw StudyError(path.string() + ": cannot open");
  char magic[8];
  if (!f.read(magic, 8) || std::string(magic, 6) != "\x93NUMPY")
    throw StudyError(path.string() + ": not a .npy file");
  unsigned char l[2];
  f.read(reinterpret_cast<char*>(l), 2);
  std::string header(static_cast<size_t>(l[0] | (l[1] << 8)), '\0');
  f.read(header.data(), static_cast<std::streamsize>(header.size()));
  std::string shape = "(";  // appended, not `"(" + …`: GCC 12's -Wrestrict false positive
  shape.append(std::to_string(rows)).append(", ").append(std::to_string(cols)).append(")");
  if (header.find("'|u1'") == std::string::npos || header.find(shape) == std::string::npos)
    throw StudyError(path.string() + ": expected uint8 of shape " + shape + " (got " + header +
                     ")");
  std::vector<uint8_t> v(rows * cols);
  if (!f.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(v.size())))
    throw StudyError(path.string() + ": truncated data");
  return v;
}

}  // namespace

Analysis readAnalysis(const fs::path& dir, const HandModel& model) {
  const fs::path sp = dir / "summary.json";
  std::ifstream sf(sp);
  if (!sf) throw StudyError(sp.string() + ": cannot open (is this a folder of handscan analyze?)");
  json j;
  try {
    j = json::parse(sf);
  } catch (const json::exception& e) {
    throw StudyError(sp.string() + ": " + e.what());
  }
  Analysis a;
  try {
    a.source = j.at("input").get<std::string>();
    a.first_pose = j.at("poses").at(0).get<size_t>();
    a.seqs = j.at("seqs").get<std::vector<int64_t>>();
    a.radius_mm = j.at("radius_mm").get<float>();
    a.colour_pose = j.at("colour_pose").get<size_t>();
    for (const auto& st : j.at("stages"))
      a.stages.push_back({st.at("name").get<std::string>(), st.at("seconds").get<double>()});
  } catch (const json::exception& e) {
    throw StudyError(sp.string() + ": " + e.what());
  }
  for (const auto& seg : model.segments())
    a.segment_names.push_back(seg.name);
  a.shapes = readShapes(dir, model);
  try {
    for (size_t k = 0; k < a.shapes.size(); ++k) {
      const json& js = j.at("segments").at(k);
      a.shapes[k].candidates = js.at("candidates").get<size_t>();
      a.shapes[k].carved = js.at("carved").get<size_t>();
      a.shapes[k].observations = js.value("observations", size_t(0));
    }
  } catch (const json::exception& e) {
    throw StudyError(sp.string() + ": segments: " + e.what());
  }
  for (const auto& s : a.shapes) {
    a.first_point.push_back(a.points);
    a.points += s.points.size();
    a.observed_share.push_back(shapeCoverage(s));
  }
  const size_t n = a.seqs.size();
  auto values = [&](const char* name) {
    FloatImage d;
    try {
      d = readNpy(dir / name);
    } catch (const std::exception& e) {
      throw StudyError(e.what());
    }
    if (static_cast<size_t>(d.rows) != a.points || static_cast<size_t>(d.cols) != n)
      throw StudyError((dir / name).string() + ": shape (" + std::to_string(d.rows) + ", " +
                       std::to_string(d.cols) + "), expected (" + std::to_string(a.points) + ", " +
                       std::to_string(n) + ") from segments/ and summary.json");
    return std::move(d.data);
  };
  a.deformation = values("deformation.npy");
  // Written since the one-sided deformation; an older folder has none.
  if (fs::exists(dir / "deformation_signed.npy"))
    a.signed_deformation = values("deformation_signed.npy");
  a.feature = readNpyU8(dir / "deformation_feature.npy", a.points, n);
  // Pose parameters, back into JointPose per pose.
  const CsvTable t(dir / "pose_params.csv");
  const size_t cp = t.column("pose"), cj = t.column("joint");
  const size_t cq[4] = {t.column("qw"), t.column("qx"), t.column("qy"), t.column("qz")};
  const size_t ct[3] = {t.column("tx"), t.column("ty"), t.column("tz")};
  std::vector<JointPose> blank;
  for (size_t k = 0; k < model.segments().size(); ++k)
    if (model.segments()[k].parent >= 0) {
      JointPose jp;
      jp.child = static_cast<int>(k);
      jp.parent = model.segments()[k].parent;
      blank.push_back(jp);
    }
  a.joints.assign(n, blank);
  for (size_t r = 0; r < t.rows(); ++r) {
    const double pose = t.number(r, cp);
    if (pose < static_cast<double>(a.first_pose) || pose >= static_cast<double>(a.first_pose + n))
      throw StudyError(t.where(r, cp) + ": pose " + t.cell(r, cp) + " outside the folder's range");
    const int child = model.segmentIndex(t.cell(r, cj));
    auto it = std::find_if(blank.begin(), blank.end(),
                           [&](const JointPose& x) { return x.child == child; });
    if (it == blank.end())
      throw StudyError(t.where(r, cj) + ": unknown joint '" + t.cell(r, cj) + "'");
    if (t.empty(r, cq[0])) continue;
    JointPose& jp = a.joints[static_cast<size_t>(pose) - a.first_pose][it - blank.begin()];
    jp.valid = true;
    jp.q = Eigen::Quaterniond(t.number(r, cq[0]), t.number(r, cq[1]), t.number(r, cq[2]),
                              t.number(r, cq[3]));
    jp.t = Eigen::Vector3d(t.number(r, ct[0]), t.number(r, ct[1]), t.number(r, ct[2]));
  }
  return a;
}

Analysis mergeAnalyses(std::vector<Analysis> parts, const std::vector<fs::path>& dirs) {
  if (parts.empty()) throw StudyError("merge: no folders");
  std::vector<size_t> order(parts.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](size_t x, size_t y) { return parts[x].first_pose < parts[y].first_pose; });
  Analysis m = parts[order[0]];
  const size_t total = std::accumulate(parts.begin(), parts.end(), size_t(0),
                                       [](size_t s, const Analysis& p) { return s + p.poses(); });
  std::vector<float> d(m.points * total);
  std::vector<uint8_t> f(m.points * total);
  // Signed values when every part has them.
  const bool with_signed =
      std::all_of(parts.begin(), parts.end(), [](const Analysis& p) { return p.hasSigned(); });
  std::vector<float> sd(with_signed ? m.points * total : 0);
  m.seqs.clear();
  m.joints.clear();
  m.stages.clear();
  size_t col = 0;
  for (size_t i : order) {
    const Analysis& p = parts[i];
    const std::string name = dirs[i].string();
    if (p.first_pose != m.first_pose + col)
      throw StudyError("merge: " + name + " starts at pose " + std::to_string(p.first_pose) +
                       " (expected " + std::to_string(m.first_pose + col) +
                       ": the ranges must follow each other without gaps or overlaps)");
    bool same = p.points == m.points && p.radius_mm == m.radius_mm;
    for (size_t k = 0; same && k < p.shapes.size(); ++k)
      same = p.shapes[k].points == parts[order[0]].shapes[k].points;
    if (!same)
      throw StudyError("merge: " + name + " has other shapes or another radius than " +
                       dirs[order[0]].string() + " (run the ranges with the same --shapes)");
    const size_t n = p.poses();
    for (size_t pt = 0; pt < m.points; ++pt)
      for (size_t j = 0; j < n; ++j) {
        d[pt * total + col + j] = p.deformation[pt * n + j];
        f[pt * total + col + j] = p.feature[pt * n + j];
        if (with_signed) sd[pt * total + col + j] = p.signed_deformation[pt * n + j];
      }
    m.seqs.insert(m.seqs.end(), p.seqs.begin(), p.seqs.end());
    m.joints.insert(m.joints.end(), p.joints.begin(), p.joints.end());
    for (const auto& st : p.stages)
      m.stages.push_back({name + ": " + st.name, st.seconds});
    col += n;
  }
  m.deformation = std::move(d);
  m.feature = std::move(f);
  m.signed_deformation = std::move(sd);
  m.one_sided.clear();
  m.source = parts[order[0]].source;
  return m;
}

json analysisSummary(const Analysis& a) {
  json j;
  j["input"] = a.source;
  j["poses"] = {a.first_pose, a.first_pose + a.poses()};
  j["pose_count"] = a.poses();
  j["seqs"] = a.seqs;
  j["radius_mm"] = a.radius_mm;
  j["colour_pose"] = a.colour_pose;
  j["points"] = a.points;
  json segs = json::array();
  for (size_t k = 0; k < a.shapes.size(); ++k)
    segs.push_back({{"name", a.shapes[k].name},
                    {"points", a.shapes[k].points.size()},
                    {"first_point", a.first_point[k]},
                    {"observed_share", a.observed_share[k]},
                    {"candidates", a.shapes[k].candidates},
                    {"carved", a.shapes[k].carved},
                    {"observations", a.shapes[k].observations}});
  j["segments"] = segs;
  // The values, with and without those nearest the observed meshes' boundaries.
  // The paper's rule; those facing their camera; of those, the counted ones (not nearest the
  // observed meshes' boundaries). Mean and P95 from 1 µm histograms: one pass, no copy of the
  // values (hundreds of millions at the paper's scale).
  struct Spread {
    size_t n = 0;
    double sum = 0;
    std::vector<uint64_t> bins;
    void add(float v) {
      ++n;
      sum += v;
      const size_t b = static_cast<size_t>(std::max(0.0f, v) * 1000.0f);
      if (b >= bins.size()) bins.resize(b + 1, 0);
      ++bins[b];
    }
    std::pair<json, json> meanP95() const {
      if (!n) return {nullptr, nullptr};
      const uint64_t k = static_cast<uint64_t>(0.95 * static_cast<double>(n - 1));
      uint64_t seen = 0;
      size_t b = 0;
      while (b < bins.size() && (seen += bins[b]) <= k)
        ++b;
      return {sum / static_cast<double>(n), (static_cast<double>(b) + 0.5) / 1000.0};
    }
  } paper, all, inner, one_sided;
  for (float v : a.one_sided)
    if (std::isfinite(v)) one_sided.add(v);
  for (size_t i = 0; i < a.deformation.size(); ++i) {
    if (!std::isfinite(a.deformation[i])) continue;
    paper.add(a.deformation[i]);
    if (a.feature[i] & kOppositeBit) continue;
    all.add(a.deformation[i]);
    if (!(a.feature[i] & kBoundaryBit)) inner.add(a.deformation[i]);
  }
  auto summary = [](const Spread& s) { return s.meanP95(); };
  const auto [m_paper, p_paper] = summary(paper);
  const auto [m_all, p_all] = summary(all);
  const auto [m_in, p_in] = summary(inner);
  j["deformation"] = {{"paper_rule_values", paper.n},
                      {"paper_rule_mean_mm", m_paper},
                      {"paper_rule_p95_mm", p_paper},
                      {"facing_away_values", paper.n - all.n},
                      {"values", all.n},
                      {"boundary_values", all.n - inner.n},
                      {"mean_mm", m_all},
                      {"p95_mm", p_all},
                      {"mean_mm_no_boundary", m_in},
                      {"p95_mm_no_boundary", p_in}};
  if (!a.one_sided.empty()) {
    const auto [m_one, p_one] = summary(one_sided);
    j["deformation"]["one_sided"] = {
        {"values", one_sided.n}, {"mean_mm", m_one}, {"p95_mm", p_one}};
  }
  json r2 = json::array();
  for (const SegmentR2& r : a.r2) {
    json joints = json::array();
    for (int x : r.joints)
      joints.push_back(a.segment_names[x]);
    r2.push_back({{"segment", a.segment_names[r.segment]},
                  {"joints", joints},
                  {"points", r.points},
                  {"values", r.values},
                  {"r2_cv", optionalNumber(r.r2_cv)},
                  {"r2_mean_share", optionalNumber(r.r2_mean_share)}});
  }
  j["r2"] = r2;
  json st = json::array();
  for (const auto& s : a.stages)
    st.push_back({{"name", s.name}, {"seconds", s.seconds}});
  j["stages"] = st;
  return j;
}

}  // namespace handscan
