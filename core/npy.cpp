#include "core/npy.h"

#include <cstdint>
#include <fstream>
#include <stdexcept>
#include <string>

namespace handscan {

void writeNpyArray(const std::filesystem::path& path, const char* descr, size_t rows, size_t cols,
                   const void* data, size_t item_bytes) {
  std::string header = std::string("{'descr': '") + descr +
                       "', 'fortran_order': False, 'shape': (" + std::to_string(rows) + ", " +
                       std::to_string(cols) + "), }";
  // Magic (6) + version (2) + length (2) + header, padded with spaces to 64 bytes, ending '\n'.
  const size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header.push_back('\n');
  std::ofstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path.string() + ": cannot write");
  f.write("\x93NUMPY\x01\x00", 8);
  const uint16_t len = static_cast<uint16_t>(header.size());
  f.put(static_cast<char>(len & 0xff)).put(static_cast<char>(len >> 8));
  f << header;
  f.write(static_cast<const char*>(data), static_cast<std::streamsize>(rows * cols * item_bytes));
  if (!f) throw std::runtime_error(path.string() + ": write failed");
}

void writeNpy(const std::filesystem::path& path, const FloatImage& image) {
  writeNpyArray(path, "<f4", static_cast<size_t>(image.rows), static_cast<size_t>(image.cols),
                image.data.data(), sizeof(float));
}

namespace {

// The first "(R, C)" of the header, as std::regex_search(R"(\((\d+), (\d+)\))") finds it, but
// scanned: libstdc++'s regex recurses once per character and overflows the stack on a header of
// thousands of digits (a header may be 65535 bytes).
bool findShape(const std::string& h, std::string* rows, std::string* cols) {
  const auto digits = [&](size_t i) {
    while (i < h.size() && h[i] >= '0' && h[i] <= '9')
      ++i;
    return i;
  };
  for (size_t at = h.find('('); at != std::string::npos; at = h.find('(', at + 1)) {
    const size_t r = at + 1, r_end = digits(r);
    if (r_end == r || h.compare(r_end, 2, ", ") != 0) continue;
    const size_t c = r_end + 2, c_end = digits(c);
    if (c_end == c || c_end >= h.size() || h[c_end] != ')') continue;
    *rows = h.substr(r, r_end - r);
    *cols = h.substr(c, c_end - c);
    return true;
  }
  return false;
}

}  // namespace

FloatImage readNpy(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(file + ": cannot open");
  char magic[8];
  if (!f.read(magic, 8) || std::string(magic, 6) != "\x93NUMPY" || magic[6] != 1)
    throw std::runtime_error(file + ": not a version-1 .npy file");
  unsigned char l[2];
  if (!f.read(reinterpret_cast<char*>(l), 2)) throw std::runtime_error(file + ": truncated header");
  std::string header(l[0] | (l[1] << 8), '\0');
  if (!f.read(header.data(), static_cast<std::streamsize>(header.size())))
    throw std::runtime_error(file + ": truncated header");
  std::string rows, cols;
  if (header.find("'<f4'") == std::string::npos || header.find("False") == std::string::npos ||
      !findShape(header, &rows, &cols))
    throw std::runtime_error(file + ": expected a 2-D little-endian float32 C-order array");
  // The shape is checked against the file before anything is allocated for it.
  auto dim = [&](const std::string& text, const char* which) {
    if (text.size() > 9)
      throw std::runtime_error(file + ": shape: " + which + " " + text.substr(0, 20) +
                               " is too large");
    return std::stoi(text);
  };
  FloatImage img;
  img.rows = dim(rows, "rows");
  img.cols = dim(cols, "columns");
  const uint64_t bytes = static_cast<uint64_t>(img.rows) * static_cast<uint64_t>(img.cols) * 4;
  std::error_code ec;
  const uint64_t have = std::filesystem::file_size(path, ec);
  const uint64_t at = 10 + header.size();
  if (ec || have < at + bytes)
    throw std::runtime_error(file + ": shape (" + std::to_string(img.rows) + ", " +
                             std::to_string(img.cols) + ") needs " + std::to_string(bytes) +
                             " bytes of data, the file has " +
                             std::to_string(have > at ? have - at : 0));
  img.data.resize(static_cast<size_t>(img.rows) * img.cols);
  if (!f.read(reinterpret_cast<char*>(img.data.data()),
              static_cast<std::streamsize>(img.data.size() * sizeof(float))))
    throw std::runtime_error(file + ": truncated data");
  return img;
}

}  // namespace handscan
