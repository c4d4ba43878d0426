// Calibration targets: a ChArUco board (OpenCV's aruco module), its specification, its corners
// in the board frame and their detection in an image. Board frame: origin at the board's outer
// corner by ArUco marker 0's square row, x along the squares' rows, y along the columns, z
// into the board (so that x × y = z points away from a camera that sees the printed side),
// millimetres. docs/calibration.md.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <stdexcept>
#include <string>
#include <vector>

namespace YAML {
class Node;
class Emitter;
}  // namespace YAML

namespace handscan::calib {

// Thrown for a bad board specification; what() names the field and the value.
class BoardSpecError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

struct BoardSpec {
  int squares_x = 11;     // squares along x
  int squares_y = 9;      // squares along y
  double square_mm = 20;  // side of one chessboard square
  double marker_mm = 15;  // side of the ArUco marker inside a white square
  std::string dictionary = "DICT_5X5_100";
  double margin_mm = 40;  // plain white paper around the squares on every side, where the
                          // projector's stripes are decoded (projector calibration)

  int corners() const { return (squares_x - 1) * (squares_y - 1); }
  double widthMm() const { return squares_x * square_mm; }
  double heightMm() const { return squares_y * square_mm; }
  // "charuco:11x9:20:15:DICT_5X5_100:40", the form --board takes and board.yaml's `spec`.
  std::string toString() const;
};

// Parses "charuco:<squares_x>x<squares_y>:<square_mm>:<marker_mm>[:<dictionary>[:<margin_mm>]]"
// or, when
// `text` names an existing file, a YAML file with the same fields (docs/calibration.md).
// Checks every field (counts 3..40, marker smaller than its square, dictionary known and large
// enough for the board's markers, margin 0..500 mm). Throws BoardSpecError naming the field and the
// value.
BoardSpec parseBoardSpec(const std::string& text);
// Throws BoardSpecError "<where>: <field>: ..." for a field out of range.
void checkBoardSpec(const BoardSpec& spec, const std::string& where);
BoardSpec loadBoardSpec(const std::filesystem::path& yaml);
// The board's fields in a YAML mapping (a board file, or target.yaml's `board:`): errors name
// `<where>: <field>`. emitBoard writes the same mapping.
BoardSpec boardFromYaml(const YAML::Node& node, const std::string& where);
void emitBoard(YAML::Emitter& out, const BoardSpec& spec);

// The outline of the rectangle [lo, hi] of the board's plane (mm), `per_edge` points along each
// edge, going round from lo: what bounds the board, or a part of it, in an image.
std::vector<Eigen::Vector2d> rectangleOutline(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
                                              int per_edge);

// The corners found in one image: ids index ChArucoBoard::corners(), pixels are OpenCV style
// (pixel centres at integers).
struct BoardDetection {
  std::vector<int> ids;
  std::vector<Eigen::Vector2d> pixels;
  int markers = 0;  // ArUco markers decoded
};

class CharucoBoard {
 public:
  explicit CharucoBoard(const BoardSpec& spec);
  ~CharucoBoard();
  CharucoBoard(const CharucoBoard&) = delete;
  CharucoBoard& operator=(const CharucoBoard&) = delete;

  const BoardSpec& spec() const { return spec_; }
  // Chessboard corner `id` in the board frame (z = 0).
  const Eigen::Vector3d& corner(int id) const { return corners_[static_cast<size_t>(id)]; }
  const std::vector<Eigen::Vector3d>& corners() const { return corners_; }

  // The printed board at `px_per_mm`, CV_8U (0 black, 255 white). Texel (i, j) covers board
  // x ∈ [i, i + 1) / px_per_mm, y ∈ [j, j + 1) / px_per_mm.
  cv::Mat draw(double px_per_mm) const;

  // Detects the markers and interpolates and refines the chessboard corners of a CV_8U image.
  // Keeps a corner only when both markers beside it were decoded.
  BoardDetection detect(const cv::Mat& gray) const;

 private:
  struct Impl;
  BoardSpec spec_;
  std::vector<Eigen::Vector3d> corners_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace handscan::calib
