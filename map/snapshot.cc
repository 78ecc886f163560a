#include "map/snapshot.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

namespace touchdown::map {
namespace {
constexpr char kMagic[8] = {'T', 'D', 'M', 'A', 'P', 'S', 'N', 'P'};

uint64_t Fnv1a(const char* data, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<uint8_t>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

class Writer {
 public:
  template <typename T>
  void Put(const T& v) {
    const char* p = reinterpret_cast<const char*>(&v);
    buf.insert(buf.end(), p, p + sizeof(T));
  }
  template <typename T>
  void PutArray(const std::vector<T>& v) {
    const char* p = reinterpret_cast<const char*>(v.data());
    buf.insert(buf.end(), p, p + v.size() * sizeof(T));
  }
  // One field of every cell, as a contiguous array (the file stores planes).
  template <typename T>
  void PutField(const std::vector<MapCell>& cells, T MapCell::*field) {
    for (const MapCell& c : cells) Put(c.*field);
  }
  std::vector<char> buf;
};

class Reader {
 public:
  Reader(const char* d, size_t n) : d_(d), n_(n) {}
  template <typename T>
  bool Get(T* v) {
    if (pos_ + sizeof(T) > n_) return false;
    std::memcpy(v, d_ + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  template <typename T>
  bool GetArray(std::vector<T>* v, size_t count) {
    if (pos_ + count * sizeof(T) > n_) return false;
    v->resize(count);
    std::memcpy(v->data(), d_ + pos_, count * sizeof(T));
    pos_ += count * sizeof(T);
    return true;
  }
  template <typename T>
  bool GetField(std::vector<MapCell>* cells, T MapCell::*field) {
    if (pos_ + cells->size() * sizeof(T) > n_) return false;
    for (MapCell& c : *cells) Get(&(c.*field));
    return true;
  }
  size_t pos() const { return pos_; }

 private:
  const char* d_;
  size_t n_, pos_ = 0;
};
}  // namespace

Status SaveSnapshot(const std::string& path, const ElevationMap& map, const Geodetic& origin) {
  Writer w;
  for (char c : kMagic) w.Put(c);
  w.Put(kSnapshotVersion);
  w.Put(origin.lat_deg);
  w.Put(origin.lon_deg);
  w.Put(origin.height_m);
  w.Put(map.options().block_size_m);
  for (double cs : map.options().cell_size_m) w.Put(cs);
  auto blocks = map.Blocks();
  std::sort(blocks.begin(), blocks.end(), [](const Block* a, const Block* b) {
    return a->key.y != b->key.y ? a->key.y < b->key.y : a->key.x < b->key.x;
  });
  w.Put(static_cast<uint64_t>(blocks.size()));
  for (const Block* b : blocks) {
    w.Put(b->key.x);
    w.Put(b->key.y);
    w.Put(b->last_update_s);
    for (const Level& L : b->levels) {
      w.Put(static_cast<int32_t>(L.n));
      w.PutField(L.cells, &MapCell::z);
      w.PutField(L.cells, &MapCell::w);
      w.PutField(L.cells, &MapCell::a);
      w.PutArray(L.targets);
      w.PutArray(L.target_quality);
      w.PutField(L.cells, &MapCell::points);
      w.PutField(L.cells, &MapCell::edges);
      w.PutField(L.cells, &MapCell::batches);
      w.Put(L.kernel_w);
      w.Put(L.kernel_w_var);
    }
  }
  w.Put(Fnv1a(w.buf.data(), w.buf.size()));
  // Atomic replace: temporary file in the same folder, fsync, rename, fsync folder.
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) return Status::Error(path + ": cannot write snapshot (" + std::strerror(errno) + ")");
  size_t done = 0;
  while (done < w.buf.size()) {
    const ssize_t n = ::write(fd, w.buf.data() + done, w.buf.size() - done);
    if (n <= 0) {
      ::close(fd);
      ::unlink(tmp.c_str());
      return Status::Error(path + ": cannot write snapshot (" + std::strerror(errno) + ")");
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    ::unlink(tmp.c_str());
    return Status::Error(path + ": cannot flush snapshot");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    ::unlink(tmp.c_str());
    return Status::Error(path + ": cannot move snapshot into place (" + std::strerror(errno) + ")");
  }
  const std::string dir = std::filesystem::path(path).parent_path().empty() ? "." : std::filesystem::path(path).parent_path().string();
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return Status::Ok();
}

StatusOr<LoadedSnapshot> LoadSnapshot(const std::string& path, ElevationMap* map, const Geodetic* expected_origin) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error(path + ": cannot open snapshot");
  std::vector<char> data((std::istreambuf_iterator<char>(in)), {});
  const size_t header = sizeof(kMagic) + sizeof(uint32_t) + 3 * sizeof(double) + (1 + kLevels) * sizeof(double) + sizeof(uint64_t);
  if (data.size() < sizeof(kMagic) || std::memcmp(data.data(), kMagic, sizeof(kMagic)) != 0) {
    return Status::Error(path + ": not a touchdown map snapshot");
  }
  if (data.size() < header + sizeof(uint64_t)) return Status::Error(path + ": snapshot is truncated");
  uint64_t stored;
  std::memcpy(&stored, data.data() + data.size() - sizeof(uint64_t), sizeof(uint64_t));
  Reader r(data.data(), data.size() - sizeof(uint64_t));
  char magic[8];
  for (char& c : magic) r.Get(&c);
  uint32_t version = 0;
  r.Get(&version);
  if (version < 2 || version > kSnapshotVersion) {
    return Status::Error(path + ": snapshot version " + std::to_string(version) + ", this build reads versions 2 to " +
                         std::to_string(kSnapshotVersion));
  }
  if (Fnv1a(data.data(), data.size() - sizeof(uint64_t)) != stored) return Status::Error(path + ": snapshot checksum mismatch (corrupt or truncated)");
  LoadedSnapshot out;
  r.Get(&out.origin.lat_deg);
  r.Get(&out.origin.lon_deg);
  r.Get(&out.origin.height_m);
  // A checksum only says the file is what was written; what was written can
  // still be wrong (an edited or hand-made file): every field is checked.
  if (!(std::abs(out.origin.lat_deg) <= 90 && std::abs(out.origin.lon_deg) <= 180 && std::abs(out.origin.height_m) <= 1e5)) {
    return Status::Error(path + ": snapshot origin is not a place (" + std::to_string(out.origin.lat_deg) + ", " +
                         std::to_string(out.origin.lon_deg) + ", " + std::to_string(out.origin.height_m) + " m)");
  }
  if (expected_origin && (std::abs(expected_origin->lat_deg - out.origin.lat_deg) > 1e-9 ||
                          std::abs(expected_origin->lon_deg - out.origin.lon_deg) > 1e-9 ||
                          std::abs(expected_origin->height_m - out.origin.height_m) > 1e-6)) {
    return Status::Error(path + ": snapshot is from another origin (" + std::to_string(out.origin.lat_deg) + ", " +
                         std::to_string(out.origin.lon_deg) + ")");
  }
  double bs;
  r.Get(&bs);
  std::array<double, kLevels> cs;
  for (double& c : cs) r.Get(&c);
  if (std::abs(bs - map->options().block_size_m) > 1e-9 || cs != map->options().cell_size_m) {
    return Status::Error(path + ": snapshot block/cell sizes differ from the configured map");
  }
  uint64_t count = 0;
  r.Get(&count);
  if (count > static_cast<uint64_t>(map->options().max_blocks)) {
    return Status::Error(path + ": snapshot holds " + std::to_string(count) + " blocks, more than map.max_blocks");
  }
  // Every block holds at least its cells' z, w and a: a count the file
  // cannot hold is refused before anything is allocated.
  size_t min_block_bytes = 2 * sizeof(int32_t) + sizeof(double);
  for (int l = 0; l < kLevels; ++l) {
    const size_t n = static_cast<size_t>(std::lround(bs / cs[l]));
    min_block_bytes += sizeof(int32_t) + n * n * 3 * sizeof(float);
  }
  if (count > (data.size() - r.pos()) / min_block_bytes) {
    return Status::Error(path + ": snapshot claims " + std::to_string(count) + " blocks, more than its size can hold");
  }
  // Block keys: within the map's coordinate bound (MapOptions::max_abs_coordinate_m), each once.
  const double max_key = map->options().max_abs_coordinate_m / bs + 1;
  // Into a fresh map, swapped in only when everything read.
  ElevationMap fresh(map->options());
  for (uint64_t k = 0; k < count; ++k) {
    BlockKey key;
    double last;
    if (!r.Get(&key.x) || !r.Get(&key.y) || !r.Get(&last)) return Status::Error(path + ": snapshot is truncated");
    if (!(std::abs(static_cast<double>(key.x)) <= max_key && std::abs(static_cast<double>(key.y)) <= max_key)) {
      return Status::Error(path + ": snapshot block key (" + std::to_string(key.x) + ", " + std::to_string(key.y) +
                           ") is beyond map.max_abs_coordinate_m");
    }
    if (fresh.Find(key)) {
      return Status::Error(path + ": snapshot holds block (" + std::to_string(key.x) + ", " + std::to_string(key.y) + ") twice");
    }
    if (!std::isfinite(last)) return Status::Error(path + ": snapshot block update time is not finite");
    Block* b = fresh.CreateBlockForLoad(key, last);
    for (Level& L : b->levels) {
      int32_t n = 0;
      if (!r.Get(&n) || n != L.n) return Status::Error(path + ": snapshot block geometry is inconsistent");
      const size_t n2 = static_cast<size_t>(n) * n;
      L.cells.resize(n2);
      if (!r.GetField(&L.cells, &MapCell::z) || !r.GetField(&L.cells, &MapCell::w) || !r.GetField(&L.cells, &MapCell::a) ||
          !r.GetArray(&L.targets, n2) || !r.GetArray(&L.target_quality, n2) ||
          !r.GetField(&L.cells, &MapCell::points) || !r.GetField(&L.cells, &MapCell::edges) ||
          (version >= 3 && !r.GetField(&L.cells, &MapCell::batches)) ||
          (version >= 4 && (!r.Get(&L.kernel_w) || !r.Get(&L.kernel_w_var)))) {
        return Status::Error(path + ": snapshot is truncated");
      }
      if (!(L.kernel_w >= 0 && L.kernel_w_var >= 0 && std::isfinite(L.kernel_w) && std::isfinite(L.kernel_w_var))) {
        return Status::Error(path + ": snapshot has an invalid level kernel");
      }
      if (version == 2) {  // no batch counts: one per observed cell (the cautious reading)
        for (MapCell& c : L.cells) c.batches = c.points > 0 ? 1 : 0;
      }
      for (const MapCell& c : L.cells) {
        if (!std::isfinite(c.z) || !(c.w >= 0) || !std::isfinite(c.w) || !std::isfinite(c.a)) {
          return Status::Error(path + ": snapshot has invalid cell values");
        }
      }
    }
  }
  fresh.FinishLoad();
  *map = std::move(fresh);
  out.blocks = count;
  return out;
}

}  // namespace touchdown::map
