// Projector calibration: the projector as an inverse camera. Its stripes, decoded with the
// one-shot decoder on the board's white margin, give the projector column of points whose
// 3-D position the calibrated cameras know (the board's pose from a room-lit frame set just
// before). docs/calibration.md.
//
// What the stripes determine: each projector column is a light surface through the projector's
// centre, so the columns fix the projector's orientation, its centre across the stripes, fx,
// cx and the radial distortion. Moving the centre along the stripes (the projector's y) changes
// no light surface, and fy, cy only place rows. Rows come from the pattern's top and bottom
// edges, where every stripe ends (rows −0.5 and height − 0.5): where the board catches them,
// the centre along the stripes and cy are fitted too, and fy when both edges are seen (else it
// follows fx at the nominal's aspect ratio). Without them those stay the nominal's, and the
// result says so.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "processing/calibration/capture.h"
#include "processing/calibration/rig_solver.h"
#include "processing/oneshot/decode.h"
#include "processing/oneshot/pattern/stripe_pattern.h"
#include "recording/recording.h"

namespace handscan::calib {

// One decoded stripe centre on the board: where it is, and which projector column lit it.
struct ProjectorObservation {
  Eigen::Vector3d world;  // mm, on the board's plane
  double column = 0;      // projector column (px) of the stripe's centre
  int frame_set = 0;      // the projector-lit frame set (index into the recording's sets)
  int camera = 0;         // index into the calibrated rig's cameras
};

struct ProjectorCaptureOptions {
  double clearance_mm = 2.5;  // centres nearer than this to the squares or the paper's edge are
                              // not used (a stripe cut by an edge is measured off centre)
  int max_centres_per_view = 4000;  // spread evenly over the view when it decodes more
  DecodeOptions decode;
};

// Where a decoded stripe ends in light falling off along it (half-way down from its lit top):
// on the pattern's top or bottom edge, if the projector's model puts it near one.
struct ProjectorEdgePoint {
  Eigen::Vector3d world;  // mm, on the board's plane
  int frame_set = 0;
  int camera = 0;
};

// A projector-lit frame set and the room-lit set whose board pose stands for it.
struct ProjectorSet {
  int frame_set = 0;     // lit
  int board_set = -1;    // room-lit, just before; -1 when there is none with a solved board
  int views = 0;         // scanner cameras that decoded stripes on the margin
  int observations = 0;  // centres kept
  int edge_points = 0;   // stripe ends kept
  std::string problem;   // why the set gives nothing
};

struct ProjectorCapture {
  std::vector<ProjectorObservation> observations;
  std::vector<ProjectorEdgePoint> edges;
  std::vector<ProjectorSet> sets;  // every projector-lit set of the recording
};

// Decodes every projector-lit set of `recording` that follows a room-lit set whose board pose
// `cameras` solved, with the calibrated scanner cameras. `projector` (the nominal) only steers
// the decoder (scan direction, its depth checks). `progress(done, total)` per lit set.
ProjectorCapture collectProjectorObservations(const store::Recording& recording,
                                              const BoardSpec& board,
                                              const CalibrationResult& cameras,
                                              const PinholeModel& projector,
                                              const StripePattern& pattern,
                                              const ProjectorCaptureOptions& options = {},
                                              const std::function<void(int, int)>& progress = {});

struct ProjectorCalibrationOptions {
  int min_sets = 4;  // lit sets with observations, at least
  int min_observations = 2000;
  double outlier_px = 1.0;         // observations further off after the first solve are dropped
  double set_outlier = 3.0;        // a set whose RMS is this × the median set's is dropped (moved)
  int min_edge_points = 100;       // stripe ends on the pattern's edges, to fit the rows at all
  int min_edge_sets = 2;           // from this many frame sets
  double edge_window_rows = 40;    // a stripe end this near an edge row (by the columns' fit) is
                                   // taken to be on it
  double edge_outlier_rows = 1.5;  // edge points further off after the first solve are dropped
  bool uncertainty = true;
};

struct ProjectorSetFit {
  int frame_set = 0;
  int observations = 0;
  double rms_px = 0;
  bool used = true;
};

struct ProjectorCalibration {
  PinholeModel projector;  // calibrated (what `held` names is the nominal's)
  int observations = 0;    // stripe centres used in the final solve
  int dropped = 0;         // as outliers
  double rms_px = 0;       // projector columns
  bool rows = false;       // the pattern's edges fitted the centre along the stripes and cy
  bool fy_fitted = false;  // and fy, both edges being seen (else fy = fx × nominal aspect)
  int edge_points = 0;     // used; from edge_sets frame sets
  int edge_sets = 0;
  int edge_dropped = 0;
  double edge_rms_rows = 0;
  double sigma_center_mm = 0;  // largest standard deviation of the centre (across the stripes
                               // only, when `rows` is false)
  double sigma_rotation_deg = 0;
  std::vector<ProjectorSetFit> sets;
  std::vector<std::string> warnings;
  std::string held;  // what is the nominal's

  int setsUsed() const;  // sets whose centres are in the fit
};

// Fits the projector to the stripe centres, then with the pattern's edges where there are
// enough, starting from `nominal`. Throws std::invalid_argument when there are fewer than
// min_sets sets or min_observations centres (naming both), std::runtime_error when a solve
// fails.
ProjectorCalibration calibrateProjector(const ProjectorCapture& capture,
                                        const PinholeModel& nominal,
                                        const ProjectorCalibrationOptions& options = {});

}  // namespace handscan::calib
