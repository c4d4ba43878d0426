// C3D files (https://www.c3d.org/, "The C3D File Format User Guide", Motion Lab Systems) of 3-D
// marker trajectories, the interchange format of biomechanics tools (Vicon Nexus, Visual3D,
// OpenSim, Mokka, ezc3d, py-c3d). Written as Intel little-endian floating-point data without
// analog channels.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace handscan {

struct C3dTrajectories {
  // One per point (marker), in data order; unique, 1-255 bytes, no leading/trailing spaces (C3D
  // pads labels with spaces, so those would not survive). The guide suggests <= 16 characters.
  std::vector<std::string> labels;
  // Optional: empty, or one per label (<= 255 bytes; trailing spaces are not preserved).
  std::vector<std::string> descriptions;
  double frame_rate_hz = 0;  // > 0
  struct Point {
    double x = 0, y = 0, z = 0;  // mm
    // mm, >= 0 when valid. 0 means "not measured" (interpolated or filtered) in C3D; it is stored
    // in 1/255 steps of the largest residual (or finer), so it comes back rounded.
    double residual = 0;
    // Missing data: stored as a C3D invalid point (residual word -1, coordinates 0), whatever the
    // other fields hold. readC3d returns residual -1 for these.
    bool valid = false;
    int camera_mask = 0;  // bit k = camera k+1 contributed; C3D has room for 7 cameras (0-127)
  };
  std::vector<std::vector<Point>> frames;  // frames[f][p], p indexes labels
};

// Writes `path` through `path` + ".partial", renamed into place only when complete, so a failed
// write leaves no half file (and an existing file stays as it was). Throws std::invalid_argument
// naming the field for bad input (rate <= 0, ragged frames, label count mismatch, ...) before
// any file is touched, and std::runtime_error naming the file when it cannot be written.
// Limits from the format: at most 2^24 frames (counts from 65535 on are stored as float, as the
// guide recommends), 7 cameras in the mask, parameter section <= 255 blocks.
void writeC3d(const std::filesystem::path& path, const C3dTrajectories& data);

// Reads what writeC3d writes and other Intel floating-point C3D files with 3-D point data
// (analog samples are skipped). valid = the residual word is not negative. Throws
// std::runtime_error naming the file and what is wrong (also for DEC/MIPS files and integer
// 3-D data, which are not supported).
C3dTrajectories readC3d(const std::filesystem::path& path);

}  // namespace handscan
