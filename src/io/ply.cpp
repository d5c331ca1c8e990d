// Binary little-endian PLY (http://paulbourke.net/dataformats/ply/). The writer emits float x y z,
// optional float nx ny nz, optional uchar red green blue, and "list uchar int vertex_indices" faces;
// the reader accepts any scalar types for those properties and skips other elements and properties.
#include "rgbdslam/io/ply.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>
#include <optional>
#include <sstream>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/image_io.h"

namespace rgbdslam {
namespace {

static_assert(std::endian::native == std::endian::little, "the PLY code writes host-order binary_little_endian");

template <class T>
void append(std::string& out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
}

void appendVertices(std::string& body, const std::vector<Eigen::Vector3f>& points, const std::vector<Eigen::Vector3f>& normals,
                    const std::vector<Rgb8>& colours) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (int k = 0; k < 3; ++k) append(body, points[i][k]);
    if (!normals.empty())
      for (int k = 0; k < 3; ++k) append(body, normals[i][k]);
    if (!colours.empty()) {
      append(body, colours[i].r);
      append(body, colours[i].g);
      append(body, colours[i].b);
    }
  }
}

std::string header(std::size_t vertices, bool normals, bool colours, std::size_t faces, bool mesh) {
  std::string h = fmt::format("ply\nformat binary_little_endian 1.0\ncomment written by rgbdslam\nelement vertex {}\n"
                              "property float x\nproperty float y\nproperty float z\n", vertices);
  if (normals) h += "property float nx\nproperty float ny\nproperty float nz\n";
  if (colours) h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (mesh) h += fmt::format("element face {}\nproperty list uchar int vertex_indices\n", faces);
  return h + "end_header\n";
}

void checkCount(const std::string& path, const char* what, std::size_t count, std::size_t vertices) {
  if (count != 0 && count != vertices)
    fail("cannot write '{}': {} {} for {} vertices (need none or one per vertex)", path, count, what, vertices);
}

// ---- reading ----

enum class Type { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

std::optional<Type> parseType(const std::string& name) {
  if (name == "char" || name == "int8") return Type::Int8;
  if (name == "uchar" || name == "uint8") return Type::UInt8;
  if (name == "short" || name == "int16") return Type::Int16;
  if (name == "ushort" || name == "uint16") return Type::UInt16;
  if (name == "int" || name == "int32") return Type::Int32;
  if (name == "uint" || name == "uint32") return Type::UInt32;
  if (name == "float" || name == "float32") return Type::Float32;
  if (name == "double" || name == "float64") return Type::Float64;
  return std::nullopt;
}

std::size_t sizeOf(Type t) {
  switch (t) {
    case Type::Int8: case Type::UInt8: return 1;
    case Type::Int16: case Type::UInt16: return 2;
    case Type::Int32: case Type::UInt32: case Type::Float32: return 4;
    case Type::Float64: return 8;
  }
  return 0;
}

template <class T>
double load(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return static_cast<double>(v);
}

double loadAs(Type t, const char* p) {
  switch (t) {
    case Type::Int8: return load<std::int8_t>(p);
    case Type::UInt8: return load<std::uint8_t>(p);
    case Type::Int16: return load<std::int16_t>(p);
    case Type::UInt16: return load<std::uint16_t>(p);
    case Type::Int32: return load<std::int32_t>(p);
    case Type::UInt32: return load<std::uint32_t>(p);
    case Type::Float32: return load<float>(p);
    case Type::Float64: return load<double>(p);
  }
  return 0.0;
}

struct Property {
  std::string name;
  Type type = Type::Float32;     ///< item type for lists
  std::optional<Type> count_type;  ///< set for list properties
};

struct Element {
  std::string name;
  std::size_t count = 0;
  std::vector<Property> properties;
};

struct PlyData {
  std::vector<Eigen::Vector3f> points, normals;
  std::vector<Rgb8> colours;
  std::vector<std::array<int, 3>> triangles;
};

class Reader {
 public:
  Reader(const std::string& path, const std::string& bytes, std::size_t offset) : path_(path), bytes_(bytes), at_(offset) {}
  const char* take(std::size_t n) {
    if (bytes_.size() - at_ < n) fail("PLY file '{}' is truncated (data ends at byte {})", path_, bytes_.size());
    const char* p = bytes_.data() + at_;
    at_ += n;
    return p;
  }
  double scalar(Type t) { return loadAs(t, take(sizeOf(t))); }
  std::size_t remaining() const { return bytes_.size() - at_; }

 private:
  const std::string& path_;
  const std::string& bytes_;
  std::size_t at_;
};

PlyData readPly(const std::string& path) {
  const std::string bytes = readFileBytes(path);  // bounded (1 GiB)
  const std::size_t end = bytes.find("end_header");
  const std::size_t body = end == std::string::npos ? end : bytes.find('\n', end);
  if (bytes.rfind("ply", 0) != 0 || body == std::string::npos) fail("'{}' is not a PLY file (no 'ply' ... 'end_header')", path);

  std::vector<Element> elements;
  bool has_format = false;
  std::istringstream header(bytes.substr(0, body));
  std::string line;
  for (int line_number = 1; std::getline(header, line); ++line_number) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream fields(line);
    std::string keyword;
    fields >> keyword;
    auto bad = [&]() { fail("PLY file '{}' header line {}: cannot parse '{}'", path, line_number, printable(line)); };
    if (keyword == "format") {
      std::string format;
      fields >> format;
      if (format != "binary_little_endian")
        fail("PLY file '{}' is '{}'; only binary_little_endian is supported", path, printable(format));
      has_format = true;
    } else if (keyword == "element") {
      Element e;
      if (!(fields >> e.name >> e.count)) bad();
      elements.push_back(e);
    } else if (keyword == "property") {
      if (elements.empty()) bad();
      std::string type, second;
      Property p;
      if (!(fields >> type)) bad();
      if (type == "list") {
        std::string count_type, item_type;
        if (!(fields >> count_type >> item_type >> p.name)) bad();
        p.count_type = parseType(count_type);
        const auto item = parseType(item_type);
        if (!p.count_type || !item) bad();
        p.type = *item;
      } else {
        const auto t = parseType(type);
        if (!t || !(fields >> p.name)) bad();
        p.type = *t;
      }
      elements.back().properties.push_back(p);
    } else if (keyword != "ply" && keyword != "comment" && keyword != "obj_info" && keyword != "end_header" &&
               !keyword.empty()) {
      bad();
    }
  }

  if (!has_format) fail("PLY file '{}' has no 'format' line", path);

  PlyData data;
  Reader in(path, bytes, body + 1);
  for (const Element& e : elements) {
    auto find = [&](const char* name) -> const Property* {
      for (const auto& p : e.properties)
        if (p.name == name && !p.count_type) return &p;
      return nullptr;
    };
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    const Property *x = find("x"), *y = find("y"), *z = find("z");
    const Property *nx = find("nx"), *ny = find("ny"), *nz = find("nz");
    const Property *red = find("red"), *green = find("green"), *blue = find("blue");
    if (is_vertex && (!x || !y || !z)) fail("PLY file '{}': vertex element lacks x, y or z", path);
    const bool has_normals = is_vertex && nx && ny && nz, has_colours = is_vertex && red && green && blue;
    if (!e.properties.empty() && e.count > in.remaining()) fail("PLY file '{}' is truncated ({} {} elements declared)", path, e.count, e.name);
    if (e.properties.empty()) continue;  // nothing to read (a huge count must not spin)
    for (std::size_t row = 0; row < e.count; ++row) {
      Eigen::Vector3f point = Eigen::Vector3f::Zero(), normal = Eigen::Vector3f::Zero();
      double rgb[3] = {0, 0, 0};
      for (const Property& p : e.properties) {
        if (p.count_type) {
          const double n = in.scalar(*p.count_type);
          // A float count type can hold NaN or a fraction (found by fuzz_ply): only whole numbers in range count.
          if (!(n >= 0 && n <= 1e6) || n != std::floor(n))
            fail("PLY file '{}': {} list of length {} in {} {}", path, p.name, n, e.name, row);
          std::vector<int> items(static_cast<std::size_t>(n));
          for (auto& item : items) {
            const double index = in.scalar(p.type);
            if (!(index >= INT_MIN && index <= INT_MAX)) fail("PLY file '{}': bad list value {} in {} {}", path, index, e.name, row);
            item = static_cast<int>(index);
          }
          if (!is_face || (p.name != "vertex_indices" && p.name != "vertex_index")) continue;
          if (items.size() < 3) fail("PLY file '{}': face {} has {} vertices", path, row, items.size());
          for (std::size_t k = 1; k + 1 < items.size(); ++k)  // polygons become triangle fans
            data.triangles.push_back({items[0], items[k], items[k + 1]});
          continue;
        }
        const double v = in.scalar(p.type);
        const bool float_type = p.type == Type::Float32 || p.type == Type::Float64;
        if (&p == x) point.x() = static_cast<float>(v);
        else if (&p == y) point.y() = static_cast<float>(v);
        else if (&p == z) point.z() = static_cast<float>(v);
        else if (&p == nx) normal.x() = static_cast<float>(v);
        else if (&p == ny) normal.y() = static_cast<float>(v);
        else if (&p == nz) normal.z() = static_cast<float>(v);
        else if (&p == red || &p == green || &p == blue)
          rgb[&p == red ? 0 : &p == green ? 1 : 2] = float_type ? v * 255.0 : v;  // float colours are 0..1
      }
      if (!is_vertex) continue;
      if (!point.allFinite() || !normal.allFinite())
        fail("PLY file '{}': vertex {} has a non-finite coordinate or normal", path, row);
      data.points.push_back(point);
      if (has_normals) data.normals.push_back(normal);
      if (has_colours) {
        auto channel = [](double c) { return static_cast<std::uint8_t>(std::lround(std::clamp(c, 0.0, 255.0))); };
        data.colours.push_back({channel(rgb[0]), channel(rgb[1]), channel(rgb[2])});
      }
    }
  }
  for (const auto& t : data.triangles)
    for (int index : t)
      if (index < 0 || static_cast<std::size_t>(index) >= data.points.size())
        fail("PLY file '{}': face index {} is outside the {} vertices", path, index, data.points.size());
  return data;
}

}  // namespace

namespace {

/// Area-weighted vertex normals of `mesh` into cloud.normals.
void accumulateVertexNormals(const TriangleMesh& mesh, PointCloud& cloud) {
  cloud.normals.assign(mesh.vertices.size(), Eigen::Vector3f::Zero());
  for (const auto& t : mesh.triangles) {
    // Unnormalised cross product: each triangle contributes in proportion to its area.
    const Eigen::Vector3f n = (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    for (int k = 0; k < 3; ++k) cloud.normals[t[k]] += n;
  }
  for (auto& n : cloud.normals)
    if (n.squaredNorm() > 0.0f) n.normalize();
}

}  // namespace

PointCloud meshVertexCloud(const TriangleMesh& mesh) {
  PointCloud cloud;
  cloud.points = mesh.vertices;
  cloud.colours = mesh.colours;
  accumulateVertexNormals(mesh, cloud);
  return cloud;
}

PointCloud meshVertexCloud(TriangleMesh&& mesh) {
  PointCloud cloud;
  accumulateVertexNormals(mesh, cloud);
  cloud.points = std::move(mesh.vertices);
  cloud.colours = std::move(mesh.colours);
  mesh = TriangleMesh{};
  return cloud;
}

void writePly(const std::string& path, const PointCloud& cloud) {
  const std::size_t n = cloud.points.size();
  checkCount(path, "colours", cloud.colours.size(), n);
  checkCount(path, "normals", cloud.normals.size(), n);
  std::string out = header(n, !cloud.normals.empty(), !cloud.colours.empty(), 0, false);
  appendVertices(out, cloud.points, cloud.normals, cloud.colours);
  writeFileAtomic(path, out);
}

void writePly(const std::string& path, const TriangleMesh& mesh) {
  const std::size_t n = mesh.vertices.size();
  checkCount(path, "colours", mesh.colours.size(), n);
  if (!mesh.colours.empty()) {  // streamed: no second copy of the mesh as one string
    PlyMeshWriter writer(path);
    for (std::size_t i = 0; i < n; ++i) writer.addVertex(mesh.vertices[i], mesh.colours[i]);
    for (const auto& t : mesh.triangles) writer.addTriangle(t[0], t[1], t[2]);
    writer.finish();
    return;
  }
  std::string out = header(n, false, !mesh.colours.empty(), mesh.triangles.size(), true);
  appendVertices(out, mesh.vertices, {}, mesh.colours);
  for (const auto& t : mesh.triangles) {
    append(out, std::uint8_t{3});
    for (int index : t) {
      if (index < 0 || static_cast<std::size_t>(index) >= n)
        fail("cannot write '{}': triangle index {} is outside the {} vertices", path, index, n);
      append(out, static_cast<std::int32_t>(index));
    }
  }
  writeFileAtomic(path, out);
}

// ---- streaming mesh writer ----

namespace {
std::size_t reservedHeaderBytes() {
  // The longest header (20-digit counts) plus an empty comment line ("comment \n") that pads the real one.
  return header(std::size_t(-1), false, true, std::size_t(-1), true).size() + 9;
}
}  // namespace

PlyMeshWriter::PlyMeshWriter(std::string path)
    : path_(std::move(path)), tmp_(path_ + ".tmp"), faces_path_(path_ + ".faces.tmp") {
  if (const std::string problem = writeProblem(path_); !problem.empty()) fail("'{}' {}", path_, problem);
  out_ = std::fopen(tmp_.c_str(), "wb");
  if (!out_) fail("cannot open '{}' for writing: {}", tmp_, std::strerror(errno));
  faces_ = std::fopen(faces_path_.c_str(), "wb+");
  if (!faces_) {
    const int err = errno;
    std::fclose(out_), out_ = nullptr;
    std::remove(tmp_.c_str());
    fail("cannot open '{}' for writing: {}", faces_path_, std::strerror(err));
  }
  std::setvbuf(out_, nullptr, _IOFBF, 1 << 20);
  std::setvbuf(faces_, nullptr, _IOFBF, 1 << 20);
  const std::string room(reservedHeaderBytes(), ' ');
  put(out_, tmp_, room.data(), room.size());
}

PlyMeshWriter::~PlyMeshWriter() {
  if (out_) std::fclose(out_), std::remove(tmp_.c_str());
  if (faces_) std::fclose(faces_), std::remove(faces_path_.c_str());
}

void PlyMeshWriter::put(std::FILE* f, const std::string& name, const void* data, std::size_t bytes) {
  if (std::fwrite(data, 1, bytes, f) != bytes)
    fail("error while writing '{}': {}{}", name, std::strerror(errno), errno == ENOSPC ? " (disk full)" : "");
}

std::int32_t PlyMeshWriter::addVertex(const Eigen::Vector3f& position, Rgb8 colour) {
  if (!out_) fail("PlyMeshWriter: addVertex after finish ('{}')", path_);
  if (vertices_ >= std::size_t(INT32_MAX)) fail("cannot write '{}': more than {} vertices", path_, INT32_MAX);
  char record[15];
  std::memcpy(record, position.data(), 12);
  record[12] = char(colour.r), record[13] = char(colour.g), record[14] = char(colour.b);
  put(out_, tmp_, record, sizeof(record));
  return std::int32_t(vertices_++);
}

void PlyMeshWriter::addTriangle(std::int32_t a, std::int32_t b, std::int32_t c) {
  if (!faces_) fail("PlyMeshWriter: addTriangle after finish ('{}')", path_);
  for (const std::int32_t i : {a, b, c})
    if (i < 0 || std::size_t(i) >= vertices_)
      fail("cannot write '{}': triangle index {} is outside the {} vertices", path_, i, vertices_);
  char record[13];
  record[0] = 3;
  const std::int32_t t[3] = {a, b, c};
  std::memcpy(record + 1, t, 12);
  put(faces_, faces_path_, record, sizeof(record));
  ++triangles_;
}

void PlyMeshWriter::finish() {
  if (!out_) fail("PlyMeshWriter: finish called twice ('{}')", path_);
  // The faces after the vertices.
  if (std::fflush(faces_) != 0 || std::fseek(faces_, 0, SEEK_SET) != 0)
    fail("error while reading back '{}': {}", faces_path_, std::strerror(errno));
  std::vector<char> buffer(1 << 20);
  for (std::size_t n; (n = std::fread(buffer.data(), 1, buffer.size(), faces_)) > 0;) put(out_, tmp_, buffer.data(), n);
  if (std::ferror(faces_)) fail("error while reading back '{}': {}", faces_path_, std::strerror(errno));
  std::fclose(faces_), faces_ = nullptr;
  std::remove(faces_path_.c_str());
  // The real header, padded to the reserved room by a comment line.
  std::string h = header(vertices_, false, true, triangles_, true);
  const std::size_t room = reservedHeaderBytes();
  const std::string first = "comment written by rgbdslam\n";
  h.insert(h.find(first) + first.size(), "comment " + std::string(room - h.size() - 9, 'x') + "\n");
  if (std::fseek(out_, 0, SEEK_SET) != 0) fail("error while writing '{}': {}", tmp_, std::strerror(errno));
  put(out_, tmp_, h.data(), h.size());
  const int closed = std::fclose(out_);
  out_ = nullptr;
  if (closed != 0) {
    const int err = errno;
    std::remove(tmp_.c_str());
    fail("error while closing '{}': {}", tmp_, std::strerror(err));
  }
  if (std::rename(tmp_.c_str(), path_.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp_.c_str());
    fail("cannot rename '{}' to '{}': {}", tmp_, path_, std::strerror(err));
  }
}

PointCloud readPlyPoints(const std::string& path) {
  PlyData d = readPly(path);
  return {std::move(d.points), std::move(d.colours), std::move(d.normals)};
}

TriangleMesh readPlyMesh(const std::string& path) {
  PlyData d = readPly(path);
  return {std::move(d.points), std::move(d.colours), std::move(d.triangles)};
}

}  // namespace rgbdslam
