#include "core/mesh.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

namespace handscan {

void writePly(const std::filesystem::path& path, const TriangleMesh& mesh,
              const std::vector<VertexScalar>& scalars, const std::vector<VertexLabel>& labels) {
  for (const auto& s : scalars)
    if (s.values.size() != mesh.vertices.size())
      throw std::invalid_argument("writePly: scalar '" + s.name + "' has wrong length");
  for (const auto& s : labels)
    if (s.values.size() != mesh.vertices.size())
      throw std::invalid_argument("writePly: label '" + s.name + "' has wrong length");
  std::ofstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path.string() + ": cannot write");
  f << "ply\nformat binary_little_endian 1.0\ncomment handscan, units mm\n";
  f << "element vertex " << mesh.vertices.size() << "\n";
  f << "property float x\nproperty float y\nproperty float z\n";
  for (const auto& s : scalars)
    f << "property float " << s.name << "\n";
  for (const auto& s : labels)
    f << "property int " << s.name << "\n";
  f << "element face " << mesh.triangles.size() << "\n";
  f << "property list uchar int vertex_indices\nend_header\n";
  std::vector<char> buf;
  const size_t stride = 12 + 4 * (scalars.size() + labels.size());
  buf.resize(stride * mesh.vertices.size());
  char* p = buf.data();
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    std::memcpy(p, mesh.vertices[i].data(), 12);
    p += 12;
    for (const auto& s : scalars)
      std::memcpy(p, &s.values[i], 4), p += 4;
    for (const auto& s : labels)
      std::memcpy(p, &s.values[i], 4), p += 4;
  }
  f.write(buf.data(), static_cast<std::streamsize>(buf.size()));
  buf.resize(13 * mesh.triangles.size());
  p = buf.data();
  for (const auto& t : mesh.triangles) {
    *p++ = 3;
    std::memcpy(p, t.data(), 12);
    p += 12;
  }
  f.write(buf.data(), static_cast<std::streamsize>(buf.size()));
  if (!f) throw std::runtime_error(path.string() + ": write failed");
}

TriangleMesh readPly(const std::filesystem::path& path) {
  return readPly(path, {}, nullptr);
}

TriangleMesh readPly(const std::filesystem::path& path, const std::vector<std::string>& names,
                     std::vector<std::vector<float>>* properties) {
  const std::string file = path.string();
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(file + ": cannot open");
  auto fail = [&](const std::string& what) { throw std::runtime_error(file + ": " + what); };
  std::string line;
  std::getline(f, line);
  if (line != "ply") fail("not a PLY file");
  bool binary = false;
  size_t nv = 0, nf = 0;
  std::vector<std::string> vprops;  // type of each vertex property
  std::vector<std::string> vnames;  // and its name
  std::string element;
  while (std::getline(f, line)) {
    std::istringstream s(line);
    std::string w;
    s >> w;
    if (w == "format") {
      std::string fmt;
      s >> fmt;
      if (fmt == "binary_little_endian")
        binary = true;
      else if (fmt != "ascii")
        fail("unsupported format '" + fmt + "'");
    } else if (w == "element") {
      std::string count;
      s >> element >> count;
      if (count.empty() || count.size() > 12 ||
          count.find_first_not_of("0123456789") != std::string::npos)
        fail("element " + element + ": expected a count (got '" + count.substr(0, 20) + "')");
      const size_t n = std::stoull(count);
      if (element == "vertex") nv = n;
      if (element == "face") nf = n;
    } else if (w == "property" && element == "vertex") {
      std::string type, name;
      s >> type >> name;
      vprops.push_back(type);
      vnames.push_back(name);
    } else if (w == "end_header") {
      break;
    }
  }
  if (vprops.size() < 3) fail("vertex element needs x, y, z");
  auto size = [&](const std::string& t) -> size_t {
    if (t == "float" || t == "int" || t == "float32" || t == "int32" || t == "uint") return 4;
    if (t == "double" || t == "float64") return 8;
    if (t == "uchar" || t == "char" || t == "uint8") return 1;
    if (t == "short" || t == "ushort") return 2;
    fail("unsupported property type '" + t + "'");
    return 0;
  };
  {
    // The counts must fit in what follows the header before anything is allocated for them: a
    // binary vertex takes its stride, a face 13 bytes; an ASCII one at least 6 and 8 bytes.
    size_t stride = 0;
    for (const auto& t : vprops)
      stride += size(t);
    const auto here = f.tellg();
    f.seekg(0, std::ios::end);
    const auto end = f.tellg();
    f.seekg(here);
    const double rest = here >= 0 && end >= here ? static_cast<double>(end - here) : 0;
    const double need = binary ? static_cast<double>(nv) * static_cast<double>(stride) +
                                     static_cast<double>(nf) * 13.0
                               : static_cast<double>(nv) * 6.0 + static_cast<double>(nf) * 8.0;
    if (need > rest)
      fail(std::to_string(nv) + " vertices and " + std::to_string(nf) +
           " faces do not fit in the " + std::to_string(static_cast<uint64_t>(rest)) +
           " bytes after the header (truncated, or a wrong count)");
    // All three: the rows are read as 12 bytes of x, y, z, so a narrower one would be read past.
    for (size_t k = 0; binary && k < 3; ++k)
      if (vprops[k] != "float" && vprops[k] != "float32")
        fail("binary vertices: property " + std::to_string(k) + " ('" + vnames[k] +
             "'): x, y, z must be float (got '" + vprops[k] + "')");
  }
  TriangleMesh mesh;
  mesh.vertices.resize(nv);
  mesh.triangles.resize(nf);
  // The asked properties: offset and type in a binary row.
  std::vector<std::pair<size_t, std::string>> wanted(names.size(), {SIZE_MAX, ""});
  if (properties) properties->assign(names.size(), std::vector<float>(nv));
  if (!names.empty() && !binary) fail("named vertex properties need a binary PLY");
  if (binary) {
    size_t stride = 0;
    for (size_t p = 0; p < vprops.size(); ++p) {
      for (size_t w = 0; w < names.size(); ++w)
        if (vnames[p] == names[w]) wanted[w] = {stride, vprops[p]};
      stride += size(vprops[p]);
    }
    for (size_t w = 0; w < names.size(); ++w)
      if (wanted[w].first == SIZE_MAX) fail("no vertex property '" + names[w] + "'");
    std::vector<char> row(stride);
    for (size_t i = 0; i < nv; ++i) {
      if (!f.read(row.data(), static_cast<std::streamsize>(stride))) fail("truncated vertices");
      std::memcpy(mesh.vertices[i].data(), row.data(), 12);
      for (size_t w = 0; w < names.size() && properties; ++w) {
        const char* q = row.data() + wanted[w].first;
        const std::string& t = wanted[w].second;
        float v = 0;
        if (t == "float" || t == "float32") {
          std::memcpy(&v, q, 4);
        } else if (t == "int" || t == "int32") {
          int32_t x;
          std::memcpy(&x, q, 4);
          v = static_cast<float>(x);
        } else if (t == "uchar" || t == "uint8") {
          v = static_cast<unsigned char>(*q);
        } else {
          fail("vertex property '" + names[w] + "': unsupported type '" + t + "'");
        }
        (*properties)[w][i] = v;
      }
    }
    for (size_t i = 0; i < nf; ++i) {
      unsigned char n = 0;
      f.read(reinterpret_cast<char*>(&n), 1);
      if (n != 3) fail("face " + std::to_string(i) + " is not a triangle");
      if (!f.read(reinterpret_cast<char*>(mesh.triangles[i].data()), 12)) fail("truncated faces");
    }
  } else {
    for (size_t i = 0; i < nv; ++i) {
      std::getline(f, line);
      std::istringstream s(line);
      if (!(s >> mesh.vertices[i].x() >> mesh.vertices[i].y() >> mesh.vertices[i].z()))
        fail("vertex " + std::to_string(i) + ": expected x y z");
    }
    for (size_t i = 0; i < nf; ++i) {
      int n = 0;
      if (!(f >> n >> mesh.triangles[i].x() >> mesh.triangles[i].y() >> mesh.triangles[i].z()) &&
          n == 3)
        fail("face " + std::to_string(i) + ": expected 3 vertex indices");
      if (n != 3) fail("face " + std::to_string(i) + " is not a triangle");
    }
  }
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k)
      if (t[k] < 0 || t[k] >= static_cast<int>(nv)) fail("face index out of range");
  return mesh;
}

size_t countBoundaryOrNonManifoldEdges(const TriangleMesh& mesh) {
  std::unordered_map<uint64_t, int> uses;
  uses.reserve(mesh.triangles.size() * 2);
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      uint32_t a = static_cast<uint32_t>(t[k]), b = static_cast<uint32_t>(t[(k + 1) % 3]);
      if (a > b) std::swap(a, b);
      ++uses[(static_cast<uint64_t>(a) << 32) | b];
    }
  return static_cast<size_t>(
      std::count_if(uses.begin(), uses.end(), [](const auto& e) { return e.second != 2; }));
}

}  // namespace handscan
