#include "optrack/api/profile_blob.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstring>
#include <memory>
#include <stdexcept>

namespace optrack::api {

static_assert(std::endian::native == std::endian::little, "the profile bytes are little-endian");

namespace {

constexpr char kMagicV1[4] = {'O', 'T', 'P', '1'};
constexpr char kMagicV2[4] = {'O', 'T', 'P', '2'};
constexpr int kMaxOrder = 3;

void put_u32(std::string& out, uint32_t v) { out.append(reinterpret_cast<const char*>(&v), sizeof v); }


// The prediction of value i of a column from the values before it, on the doubles' bit
// patterns as unsigned integers (wrapping): polynomial extrapolation of `order` (at most the
// values there are). Integer arithmetic, so that the encoder and the decoder predict the same
// bits whatever the compiler does with floating point (contraction into FMA, say): the
// round trip is exact by construction, NaN payloads and signed zeros included.
uint64_t predict(const uint64_t* b, std::size_t i, int order) {
  switch (std::min<std::size_t>(static_cast<std::size_t>(order), i)) {
    case 0: return 0;
    case 1: return b[i - 1];
    case 2: return 2 * b[i - 1] - b[i - 2];
    default: return 3 * b[i - 1] - 3 * b[i - 2] + b[i - 3];
  }
}

// A residual as the small unsigned number it is near zero (zig-zag), and back.
uint64_t zigzag(uint64_t r) { return (r << 1) ^ static_cast<uint64_t>(static_cast<int64_t>(r) >> 63); }
uint64_t unzigzag(uint64_t z) { return (z >> 1) ^ (0 - (z & 1)); }
unsigned byte_count(uint64_t z) { return static_cast<unsigned>((std::bit_width(z) + 7) / 8); }

// One column of n doubles (OTP2): the prediction order (a byte, the one of 0-3 giving the
// fewest bytes), then a nibble per value (the low one first) with the byte count 0-8 of its
// zig-zagged residual, then the residuals' bytes (little-endian, only as many as counted).
// Speed profiles are smooth in s: a smooth profile's column takes about half of its 8 n bytes.
// (On the worker's path: a few integer operations per value, no allocation beyond `out`; the
// values go two at a time, one nibble byte each, with the order's prediction fixed in the
// loop: 0.71 M instructions per small job before, docs/performance.md §4.2.)
template <int kOrder>
char* put_residuals(const double* v, std::size_t n, unsigned char* nibbles, char* w) {
  const auto bits = [v](std::size_t i) { return std::bit_cast<uint64_t>(v[i]); };
  const auto residual = [&](std::size_t i) -> uint64_t {
    if constexpr (kOrder == 0) {
      return zigzag(bits(i));
    } else {
      if (i < static_cast<std::size_t>(kOrder)) {  // the first values: the neighbours they have
        uint64_t b[kMaxOrder];
        for (std::size_t k = 0; k <= i; ++k) b[k] = bits(k);
        return zigzag(bits(i) - predict(b, i, kOrder));
      }
      if constexpr (kOrder == 1) return zigzag(bits(i) - bits(i - 1));
      if constexpr (kOrder == 2) return zigzag(bits(i) - (2 * bits(i - 1) - bits(i - 2)));
      return zigzag(bits(i) - (3 * bits(i - 1) - 3 * bits(i - 2) + bits(i - 3)));
    }
  };
  std::size_t i = 0;
  for (; i + 1 < n; i += 2) {
    const uint64_t z0 = residual(i), z1 = residual(i + 1);
    const unsigned c0 = byte_count(z0), c1 = byte_count(z1);
    nibbles[i / 2] = static_cast<unsigned char>(c0 | (c1 << 4));
    std::memcpy(w, &z0, sizeof z0);
    w += c0;
    std::memcpy(w, &z1, sizeof z1);
    w += c1;
  }
  if (i < n) {
    const uint64_t z = residual(i);
    const unsigned c = byte_count(z);
    nibbles[i / 2] = static_cast<unsigned char>(c);
    std::memcpy(w, &z, sizeof z);
    w += c;
  }
  return w;
}

// Room for a column's worst case, reused from one column to the next and never zero-filled
// (resizing the string by as much zero-filled 8 n bytes per column only for most of them to
// be cut again: 0.1 M instructions of memset per small job).
class ColumnRoom {
 public:
  char* get(std::size_t bytes) {
    if (bytes > size_) {
      room_ = std::make_unique_for_overwrite<char[]>(bytes);
      size_ = bytes;
    }
    return room_.get();
  }

 private:
  std::unique_ptr<char[]> room_;
  std::size_t size_ = 0;
};

void put_column(std::string& out, const double* v, std::size_t n, ColumnRoom& room) {
  const auto bits = [v](std::size_t i) { return std::bit_cast<uint64_t>(v[i]); };
  // The order: the fewest bytes on every 4th value (the bytes of a smooth column vary slowly).
  std::array<uint64_t, kMaxOrder + 1> cost{};
  for (std::size_t i = kMaxOrder; i < n; i += 4) {
    const uint64_t x = bits(i), p1 = bits(i - 1), p2 = bits(i - 2), p3 = bits(i - 3);
    cost[0] += byte_count(zigzag(x));
    cost[1] += byte_count(zigzag(x - p1));
    cost[2] += byte_count(zigzag(x - 2 * p1 + p2));
    cost[3] += byte_count(zigzag(x - 3 * p1 + 3 * p2 - p3));
  }
  const int order = static_cast<int>(std::min_element(cost.begin(), cost.end()) - cost.begin());
  const std::size_t nibble_bytes = (n + 1) / 2;
  // Room for the worst case: each residual is stored as 8 bytes, of which only its count are
  // kept (the next one's overwrite the rest); what was written is then appended. Every byte
  // up to the end is written: the order, a nibble byte per two values, the residuals.
  char* const base = room.get(1 + nibble_bytes + 8 * n + 8);
  base[0] = static_cast<char>(order);
  auto* const nibbles = reinterpret_cast<unsigned char*>(base + 1);
  char* const w = base + 1 + nibble_bytes;
  char* end = w;
  switch (order) {
    case 0: end = put_residuals<0>(v, n, nibbles, w); break;
    case 1: end = put_residuals<1>(v, n, nibbles, w); break;
    case 2: end = put_residuals<2>(v, n, nibbles, w); break;
    default: end = put_residuals<3>(v, n, nibbles, w); break;
  }
  out.append(base, static_cast<std::size_t>(end - base));
}

class Reader {
 public:
  explicit Reader(std::string_view bytes) : b_(bytes) {}
  void take(void* dst, std::size_t n) {
    if (b_.size() - at_ < n) throw std::invalid_argument("profile bytes cut short");
    std::memcpy(dst, b_.data() + at_, n);
    at_ += n;
  }
  uint32_t u32() {
    uint32_t v = 0;
    take(&v, sizeof v);
    return v;
  }
  unsigned char byte() {
    unsigned char v = 0;
    take(&v, 1);
    return v;
  }
  // OTP1: n f64s.
  std::vector<double> doubles(std::size_t n) {
    if ((b_.size() - at_) / sizeof(double) < n) throw std::invalid_argument("profile bytes cut short");
    std::vector<double> v(n);
    take(v.data(), n * sizeof(double));
    return v;
  }
  // OTP2: a column of n doubles written by put_column, into dst.
  void column(double* dst, std::size_t n) {
    const unsigned char order = byte();
    if (order > kMaxOrder) throw std::invalid_argument("profile bytes: unknown prediction order");
    const std::size_t nibble_bytes = (n + 1) / 2;
    if (b_.size() - at_ < nibble_bytes) throw std::invalid_argument("profile bytes cut short");
    const auto* nibbles = reinterpret_cast<const unsigned char*>(b_.data() + at_);
    at_ += nibble_bytes;
    std::vector<uint64_t> b(n);
    for (std::size_t i = 0; i < n; ++i) {
      const unsigned count = (nibbles[i / 2] >> (4 * (i % 2))) & 0xf;
      if (count > 8) throw std::invalid_argument("profile bytes: bad residual length");
      if (b_.size() - at_ < count) throw std::invalid_argument("profile bytes cut short");
      uint64_t z = 0;
      for (unsigned k = 0; k < count; ++k) z |= static_cast<uint64_t>(static_cast<unsigned char>(b_[at_ + k])) << (8 * k);
      at_ += count;
      b[i] = predict(b.data(), i, order) + unzigzag(z);
      dst[i] = std::bit_cast<double>(b[i]);
    }
  }
  std::vector<double> column(std::size_t n) {
    check_column_room(n);
    std::vector<double> v(n);
    column(v.data(), n);
    return v;
  }
  // `columns` columns of n values take at least an order byte and n / 2 bytes of lengths
  // each: counts the bytes cannot hold are refused before anything is allocated for them.
  void check_column_room(uint64_t n, uint64_t columns = 1) const {
    if (columns != 0 && (b_.size() - at_) / columns < 1 + (n + 1) / 2) {
      throw std::invalid_argument("profile bytes cut short");
    }
  }
  bool done() const { return at_ == b_.size(); }

 private:
  std::string_view b_;
  std::size_t at_ = 0;
};

// OTP1: a matrix row-major, as f64.
Eigen::MatrixXd read_matrix_v1(Reader& in, uint32_t rows, uint32_t cols) {
  const std::vector<double> v = in.doubles(static_cast<std::size_t>(rows) * cols);
  Eigen::MatrixXd m(rows, cols);
  for (uint32_t r = 0; r < rows; ++r) {
    for (uint32_t c = 0; c < cols; ++c) m(r, c) = v[static_cast<std::size_t>(r) * cols + c];
  }
  return m;
}

// OTP2: a matrix column by column (a joint's torques are smooth along the path, a row's are not).
void put_matrix(std::string& out, const Eigen::MatrixXd& m, ColumnRoom& room) {
  for (Eigen::Index c = 0; c < m.cols(); ++c) put_column(out, m.col(c).data(), static_cast<std::size_t>(m.rows()), room);
}

Eigen::MatrixXd read_matrix(Reader& in, uint32_t rows, uint32_t cols) {
  in.check_column_room(rows, cols);
  Eigen::MatrixXd m(rows, cols);
  for (uint32_t c = 0; c < cols; ++c) in.column(m.col(c).data(), rows);
  return m;
}

std::optional<engine::BindingRow> active_entry(unsigned char kind, uint32_t joint) {
  if (kind > 4) throw std::invalid_argument("profile bytes: unknown limit kind");
  if (kind == 0) return std::nullopt;
  return engine::BindingRow{static_cast<engine::RowKind>(kind - 1), static_cast<int>(joint)};
}

// The active entries: OTP1 one by one (kind byte, joint u32), OTP2 in runs.
void read_active(Reader& in, uint32_t count, bool runs_of_entries, engine::Profile& p) {
  if (!runs_of_entries) {
    p.active.reserve(std::min<uint32_t>(count, 1u << 20));
    for (uint32_t i = 0; i < count; ++i) {
      const unsigned char kind = in.byte();
      p.active.push_back(active_entry(kind, in.u32()));
    }
    return;
  }
  // One entry per node (or none): a count beyond the nodes is not a profile's.
  if (count > p.s.size()) throw std::invalid_argument("profile bytes: more active entries than nodes");
  const uint32_t runs = in.u32();
  for (uint32_t r = 0; r < runs; ++r) {
    const uint32_t length = in.u32();
    const unsigned char kind = in.byte();
    const auto entry = active_entry(kind, in.u32());
    if (length > count - p.active.size()) throw std::invalid_argument("profile bytes: active runs too long");
    p.active.insert(p.active.end(), length, entry);
  }
  if (p.active.size() != count) throw std::invalid_argument("profile bytes: active runs too short");
}

// After the magic: OTP1 (f64 columns, row-major matrices, active entries one by one) or OTP2
// (predicted columns, matrices by column, active entries in runs).
engine::Profile decode_after_magic(Reader& in, bool v2) {
  uint32_t n[7];
  for (auto& v : n) v = in.u32();
  const unsigned char flags = in.byte();
  const auto column = [&](uint32_t count) { return v2 ? in.column(count) : in.doubles(count); };
  const auto matrix = [&](uint32_t rows, uint32_t cols) {
    return v2 ? read_matrix(in, rows, cols) : read_matrix_v1(in, rows, cols);
  };
  engine::Profile p;
  p.linear_x = (flags & 1) != 0;
  p.s = column(n[0]);
  p.x = column(n[1]);
  p.u = column(n[2]);
  p.t = column(n[3]);
  p.tau = matrix(n[4], n[5]);
  read_active(in, n[6], v2, p);
  if ((flags & 2) != 0) {
    const uint32_t rows = in.u32();
    const uint32_t cols = in.u32();
    p.control = matrix(rows, cols);
  }
  return p;
}

}  // namespace

std::string encode_profile(const engine::Profile& p) {
  const auto rows = static_cast<std::size_t>(p.tau.rows());
  const auto cols = static_cast<std::size_t>(p.tau.cols());
  std::string out;
  // At most 8.5 bytes per double and a byte per column; usually about half of it.
  out.reserve(64 + (p.s.size() + p.x.size() + p.u.size() + p.t.size() + rows * cols +
                    static_cast<std::size_t>(p.control.size())) * 9);
  out.append(kMagicV2, sizeof kMagicV2);
  for (const std::size_t n : {p.s.size(), p.x.size(), p.u.size(), p.t.size(), rows, cols, p.active.size()}) {
    put_u32(out, static_cast<uint32_t>(n));
  }
  const bool has_control = p.control.size() > 0;
  out += static_cast<char>((p.linear_x ? 1 : 0) | (has_control ? 2 : 0));
  ColumnRoom room;
  for (const auto* v : {&p.s, &p.x, &p.u, &p.t}) put_column(out, v->data(), v->size(), room);
  put_matrix(out, p.tau, room);
  // The active limits in runs of equal entries (a limit stays active over whole arcs: a
  // profile of 2000 nodes has a handful of runs).
  const auto code = [](const std::optional<engine::BindingRow>& a) {
    return std::pair<unsigned char, uint32_t>(a ? static_cast<unsigned char>(1 + static_cast<int>(a->kind)) : 0,
                                              a ? static_cast<uint32_t>(a->joint) : 0u);
  };
  const std::size_t runs_at = out.size();
  put_u32(out, 0);
  uint32_t runs = 0;
  for (std::size_t i = 0; i < p.active.size();) {
    std::size_t j = i + 1;
    while (j < p.active.size() && code(p.active[j]) == code(p.active[i])) ++j;
    const auto [kind, joint] = code(p.active[i]);
    put_u32(out, static_cast<uint32_t>(j - i));
    out += static_cast<char>(kind);
    put_u32(out, joint);
    ++runs;
    i = j;
  }
  std::memcpy(out.data() + runs_at, &runs, sizeof runs);
  if (has_control) {
    put_u32(out, static_cast<uint32_t>(p.control.rows()));
    put_u32(out, static_cast<uint32_t>(p.control.cols()));
    put_matrix(out, p.control, room);
  }
  return out;
}

engine::Profile decode_profile(std::string_view bytes) {
  Reader in(bytes);
  char magic[4];
  in.take(magic, sizeof magic);
  const bool v2 = std::memcmp(magic, kMagicV2, sizeof magic) == 0;
  // (OTP1: a row stored before OTP2)
  if (!v2 && std::memcmp(magic, kMagicV1, sizeof magic) != 0) throw std::invalid_argument("not profile bytes");
  engine::Profile p = decode_after_magic(in, v2);
  if (!in.done()) throw std::invalid_argument("profile bytes: trailing data");
  return p;
}

}  // namespace optrack::api
