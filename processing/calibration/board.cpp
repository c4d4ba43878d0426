#include "processing/calibration/board.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <map>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

namespace handscan::calib {
namespace fs = std::filesystem;
namespace {

struct DictionaryInfo {
  cv::aruco::PREDEFINED_DICTIONARY_NAME id;
  int size;
};

const std::map<std::string, DictionaryInfo>& dictionaries() {
  using namespace cv::aruco;
  static const std::map<std::string, DictionaryInfo> d = {
      {"DICT_4X4_50", {DICT_4X4_50, 50}},
      {"DICT_4X4_100", {DICT_4X4_100, 100}},
      {"DICT_4X4_250", {DICT_4X4_250, 250}},
      {"DICT_4X4_1000", {DICT_4X4_1000, 1000}},
      {"DICT_5X5_50", {DICT_5X5_50, 50}},
      {"DICT_5X5_100", {DICT_5X5_100, 100}},
      {"DICT_5X5_250", {DICT_5X5_250, 250}},
      {"DICT_5X5_1000", {DICT_5X5_1000, 1000}},
      {"DICT_6X6_50", {DICT_6X6_50, 50}},
      {"DICT_6X6_100", {DICT_6X6_100, 100}},
      {"DICT_6X6_250", {DICT_6X6_250, 250}},
      {"DICT_6X6_1000", {DICT_6X6_1000, 1000}},
      {"DICT_7X7_50", {DICT_7X7_50, 50}},
      {"DICT_7X7_100", {DICT_7X7_100, 100}},
      {"DICT_7X7_250", {DICT_7X7_250, 250}},
      {"DICT_7X7_1000", {DICT_7X7_1000, 1000}},
      {"DICT_ARUCO_ORIGINAL", {DICT_ARUCO_ORIGINAL, 1024}}};
  return d;
}

[[noreturn]] void bad(const std::string& where, const std::string& field, const std::string& what) {
  throw BoardSpecError(where + ": " + field + ": " + what);
}

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

void checkBoardSpec(const BoardSpec& b, const std::string& where) {
  if (b.squares_x < 3 || b.squares_x > 40)
    bad(where, "squares_x", "must be 3..40, got " + std::to_string(b.squares_x));
  if (b.squares_y < 3 || b.squares_y > 40)
    bad(where, "squares_y", "must be 3..40, got " + std::to_string(b.squares_y));
  if (!(b.square_mm >= 1 && b.square_mm <= 500))
    bad(where, "square_mm", "must be 1..500 mm, got " + num(b.square_mm));
  if (!(b.marker_mm > 0 && b.marker_mm < b.square_mm))
    bad(where, "marker_mm",
        "must be above 0 and below square_mm (" + num(b.square_mm) + "), got " + num(b.marker_mm));
  const auto it = dictionaries().find(b.dictionary);
  if (it == dictionaries().end()) {
    std::string known;
    for (const auto& [name, info] : dictionaries())
      known += (known.empty() ? "" : ", ") + name;
    bad(where, "dictionary", "unknown '" + b.dictionary + "' (known: " + known + ")");
  }
  if (!(b.margin_mm >= 0 && b.margin_mm <= 500))
    bad(where, "margin_mm", "must be 0..500 mm, got " + num(b.margin_mm));
  const int markers = b.squares_x * b.squares_y / 2;
  if (markers > it->second.size)
    bad(where, "dictionary",
        b.dictionary + " has " + std::to_string(it->second.size) + " markers, the board needs " +
            std::to_string(markers));
}

namespace {

// Whether `convert` (std::stoi, std::stod) reads all of `s` into *v; *v stays as it was when
// it throws.
template <typename T, typename Convert>
bool readsWhole(const std::string& s, Convert convert, T* v) {
  size_t used = 0;
  try {
    *v = convert(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  return used != 0 && used == s.size();
}

int parseInt(const std::string& s, const std::string& where, const std::string& field) {
  int v = 0;
  if (!readsWhole(
          s, [](const std::string& t, size_t* used) { return std::stoi(t, used); }, &v))
    bad(where, field, "expected an integer, got '" + s + "'");
  return v;
}

double parseDouble(const std::string& s, const std::string& where, const std::string& field) {
  double v = 0;
  if (!readsWhole(
          s, [](const std::string& t, size_t* used) { return std::stod(t, used); }, &v) ||
      !std::isfinite(v))
    bad(where, field, "expected a number (mm), got '" + s + "'");
  return v;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> parts;
  std::string cur;
  for (char c : s) {
    if (c == sep) {
      parts.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  parts.push_back(cur);
  return parts;
}

}  // namespace

std::string BoardSpec::toString() const {
  return "charuco:" + std::to_string(squares_x) + "x" + std::to_string(squares_y) + ":" +
         num(square_mm) + ":" + num(marker_mm) + ":" + dictionary + ":" + num(margin_mm);
}

BoardSpec parseBoardSpec(const std::string& text) {
  std::error_code ec;
  if (text.rfind("charuco:", 0) != 0 && fs::is_regular_file(text, ec)) return loadBoardSpec(text);
  const std::string where = "--board '" + text + "'";
  const auto parts = split(text, ':');
  if (parts.empty() || parts[0] != "charuco")
    bad(where, "type",
        "expected 'charuco:<squares_x>x<squares_y>:<square_mm>:<marker_mm>[:<dictionary>[:<margin_"
        "mm>]]' or a board YAML file");
  if (parts.size() < 4 || parts.size() > 6)
    bad(where, "format",
        "expected 'charuco:<squares_x>x<squares_y>:<square_mm>:<marker_mm>[:<dictionary>[:<margin_"
        "mm>]]', got " +
            std::to_string(parts.size()) + " fields");
  const auto dims = split(parts[1], 'x');
  if (dims.size() != 2) bad(where, "squares", "expected <x>x<y>, got '" + parts[1] + "'");
  BoardSpec b;
  b.squares_x = parseInt(dims[0], where, "squares_x");
  b.squares_y = parseInt(dims[1], where, "squares_y");
  b.square_mm = parseDouble(parts[2], where, "square_mm");
  b.marker_mm = parseDouble(parts[3], where, "marker_mm");
  if (parts.size() >= 5) b.dictionary = parts[4];
  if (parts.size() == 6) b.margin_mm = parseDouble(parts[5], where, "margin_mm");
  checkBoardSpec(b, where);
  return b;
}

BoardSpec boardFromYaml(const YAML::Node& n, const std::string& where) {
  if (!n.IsMap()) bad(where, "board", "expected a mapping of the board's fields");
  const std::string type = n["type"] ? n["type"].as<std::string>("") : "";
  if (type != "charuco") bad(where, "type", "expected 'charuco', got '" + type + "'");
  BoardSpec b;
  auto field = [&](const char* key, auto& value) {
    if (!n[key]) bad(where, key, "missing");
    try {
      value = n[key].as<std::decay_t<decltype(value)>>();
    } catch (const YAML::Exception&) {
      bad(where, key, "not a valid value: '" + n[key].as<std::string>("?") + "'");
    }
  };
  field("squares_x", b.squares_x);
  field("squares_y", b.squares_y);
  field("square_mm", b.square_mm);
  field("marker_mm", b.marker_mm);
  if (n["dictionary"]) field("dictionary", b.dictionary);
  if (n["margin_mm"]) field("margin_mm", b.margin_mm);
  checkBoardSpec(b, where);
  return b;
}

BoardSpec loadBoardSpec(const fs::path& yaml) {
  YAML::Node n;
  try {
    n = YAML::LoadFile(yaml.string());
  } catch (const YAML::Exception& e) {
    bad(yaml.string(), "YAML", e.what());
  }
  return boardFromYaml(n, yaml.string());
}

void emitBoard(YAML::Emitter& y, const BoardSpec& b) {
  y << YAML::BeginMap << YAML::Key << "type" << YAML::Value << "charuco";
  y << YAML::Key << "squares_x" << YAML::Value << b.squares_x;
  y << YAML::Key << "squares_y" << YAML::Value << b.squares_y;
  y << YAML::Key << "square_mm" << YAML::Value << b.square_mm;
  y << YAML::Key << "marker_mm" << YAML::Value << b.marker_mm;
  y << YAML::Key << "dictionary" << YAML::Value << b.dictionary;
  y << YAML::Key << "margin_mm" << YAML::Value << b.margin_mm << YAML::EndMap;
}

std::vector<Eigen::Vector2d> rectangleOutline(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
                                              int per_edge) {
  const Eigen::Vector2d corners[5] = {lo, {hi.x(), lo.y()}, hi, {lo.x(), hi.y()}, lo};
  std::vector<Eigen::Vector2d> out;
  for (int e = 0; e < 4; ++e)
    for (int i = 0; i < per_edge; ++i)
      out.push_back(corners[e] + (corners[e + 1] - corners[e]) * (double(i) / per_edge));
  return out;
}

struct CharucoBoard::Impl {
  cv::Ptr<cv::aruco::Dictionary> dictionary;
  cv::Ptr<cv::aruco::CharucoBoard> board;
  cv::Ptr<cv::aruco::DetectorParameters> params;
};

CharucoBoard::CharucoBoard(const BoardSpec& spec) : spec_(spec), impl_(std::make_unique<Impl>()) {
  checkBoardSpec(spec, "board");
  impl_->dictionary = cv::aruco::getPredefinedDictionary(dictionaries().at(spec.dictionary).id);
  impl_->board = cv::aruco::CharucoBoard::create(
      spec.squares_x, spec.squares_y, static_cast<float>(spec.square_mm),
      static_cast<float>(spec.marker_mm), impl_->dictionary);
  impl_->params = cv::aruco::DetectorParameters::create();
  impl_->params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
  // OpenCV's chessboard corners are (x, y) = (i + 1, j + 1) squares, row-major over x; the
  // same in double precision, so that no float rounding reaches the solver.
  for (int j = 1; j < spec.squares_y; ++j)
    for (int i = 1; i < spec.squares_x; ++i)
      corners_.emplace_back(i * spec.square_mm, j * spec.square_mm, 0.0);
  for (size_t k = 0; k < corners_.size(); ++k) {
    const cv::Point3f& c = impl_->board->chessboardCorners[k];
    if (std::abs(c.x - corners_[k].x()) > 1e-3 || std::abs(c.y - corners_[k].y()) > 1e-3)
      throw std::logic_error("CharucoBoard: OpenCV's corner order differs from the expected");
  }
}

CharucoBoard::~CharucoBoard() = default;

cv::Mat CharucoBoard::draw(double px_per_mm) const {
  const int w = static_cast<int>(std::lround(spec_.widthMm() * px_per_mm));
  const int h = static_cast<int>(std::lround(spec_.heightMm() * px_per_mm));
  cv::Mat img;
  impl_->board->draw(cv::Size(w, h), img, 0, 1);
  return img;
}

BoardDetection CharucoBoard::detect(const cv::Mat& gray) const {
  BoardDetection d;
  std::vector<std::vector<cv::Point2f>> marker_corners, rejected;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(gray, impl_->dictionary, marker_corners, marker_ids, impl_->params,
                           rejected);
  d.markers = static_cast<int>(marker_ids.size());
  if (marker_ids.size() < 2) return d;
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray, impl_->board, corners, ids,
                                       cv::noArray(), cv::noArray(), 2);
  if (corners.empty()) return d;
  // The interpolation's own refinement starts from a homography guess; refine again on the
  // saddle with a 9 × 9 window (inside the white margin of the default board's squares
  // wherever views within 60° of face on put them).
  cv::cornerSubPix(gray, corners, cv::Size(4, 4), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
  for (size_t k = 0; k < corners.size(); ++k) {
    d.ids.push_back(ids[k]);
    d.pixels.emplace_back(corners[k].x, corners[k].y);
  }
  return d;
}

}  // namespace handscan::calib
