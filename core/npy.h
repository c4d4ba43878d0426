// NumPy .npy files (format 1.0, little-endian float32, C order): depth maps and other images
// that numpy users open with np.load.
#pragma once

#include <cstddef>
#include <filesystem>
#include <vector>

namespace handscan {

struct FloatImage {
  int rows = 0;
  int cols = 0;
  std::vector<float> data;  // row-major
  float at(int r, int c) const { return data[static_cast<size_t>(r) * cols + c]; }
};

void writeNpy(const std::filesystem::path& path, const FloatImage& image);
// Any 2-D C-order array: `descr` is numpy's ('<f4', '|u1', …), `data` rows × cols items.
void writeNpyArray(const std::filesystem::path& path, const char* descr, size_t rows, size_t cols,
                   const void* data, size_t item_bytes);
// Throws std::runtime_error naming the file when it is not a 2-D little-endian float32 array.
FloatImage readNpy(const std::filesystem::path& path);

}  // namespace handscan
