#include "optrack/api/profile_blob.hpp"

#include <bit>
#include <cstdint>
#include <cstring>
#include <stdexcept>

namespace optrack::api {

static_assert(std::endian::native == std::endian::little, "the profile bytes are little-endian");

namespace {

constexpr char kMagic[4] = {'O', 'T', 'P', '1'};

void put_u32(std::string& out, uint32_t v) { out.append(reinterpret_cast<const char*>(&v), sizeof v); }

void put_doubles(std::string& out, const double* p, std::size_t n) {
  out.append(reinterpret_cast<const char*>(p), n * sizeof(double));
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
  std::vector<double> doubles(std::size_t n) {
    if ((b_.size() - at_) / sizeof(double) < n) throw std::invalid_argument("profile bytes cut short");
    std::vector<double> v(n);
    take(v.data(), n * sizeof(double));
    return v;
  }
  bool done() const { return at_ == b_.size(); }

 private:
  std::string_view b_;
  std::size_t at_ = 0;
};

// A matrix row-major, as f64.
void put_matrix(std::string& out, const Eigen::MatrixXd& m) {
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) {
      const double v = m(r, c);
      put_doubles(out, &v, 1);
    }
  }
}

Eigen::MatrixXd read_matrix(Reader& in, uint32_t rows, uint32_t cols) {
  const std::vector<double> v = in.doubles(static_cast<std::size_t>(rows) * cols);
  Eigen::MatrixXd m(rows, cols);
  for (uint32_t r = 0; r < rows; ++r) {
    for (uint32_t c = 0; c < cols; ++c) m(r, c) = v[static_cast<std::size_t>(r) * cols + c];
  }
  return m;
}

}  // namespace

std::string encode_profile(const engine::Profile& p) {
  const auto rows = static_cast<std::size_t>(p.tau.rows());
  const auto cols = static_cast<std::size_t>(p.tau.cols());
  std::string out;
  out.reserve(4 + 7 * 4 + 1 + (p.s.size() + p.x.size() + p.u.size() + p.t.size() + rows * cols) * 8 +
              p.active.size() * 5);
  out.append(kMagic, sizeof kMagic);
  for (const std::size_t n : {p.s.size(), p.x.size(), p.u.size(), p.t.size(), rows, cols, p.active.size()}) {
    put_u32(out, static_cast<uint32_t>(n));
  }
  const bool has_control = p.control.size() > 0;
  out += static_cast<char>((p.linear_x ? 1 : 0) | (has_control ? 2 : 0));
  for (const auto* v : {&p.s, &p.x, &p.u, &p.t}) put_doubles(out, v->data(), v->size());
  put_matrix(out, p.tau);
  for (const auto& a : p.active) {
    out += static_cast<char>(a ? 1 + static_cast<int>(a->kind) : 0);
    put_u32(out, a ? static_cast<uint32_t>(a->joint) : 0u);
  }
  if (has_control) {
    put_u32(out, static_cast<uint32_t>(p.control.rows()));
    put_u32(out, static_cast<uint32_t>(p.control.cols()));
    put_matrix(out, p.control);
  }
  return out;
}

engine::Profile decode_profile(std::string_view bytes) {
  Reader in(bytes);
  char magic[4];
  in.take(magic, sizeof magic);
  if (std::memcmp(magic, kMagic, sizeof magic) != 0) throw std::invalid_argument("not profile bytes");
  uint32_t n[7];
  for (auto& v : n) v = in.u32();
  unsigned char flags = 0;
  in.take(&flags, 1);
  engine::Profile p;
  p.linear_x = (flags & 1) != 0;
  p.s = in.doubles(n[0]);
  p.x = in.doubles(n[1]);
  p.u = in.doubles(n[2]);
  p.t = in.doubles(n[3]);
  p.tau = read_matrix(in, n[4], n[5]);
  p.active.reserve(n[6]);
  for (uint32_t i = 0; i < n[6]; ++i) {
    unsigned char kind = 0;
    in.take(&kind, 1);
    const uint32_t joint = in.u32();
    if (kind > 4) throw std::invalid_argument("profile bytes: unknown limit kind");
    if (kind == 0) {
      p.active.emplace_back(std::nullopt);
    } else {
      p.active.emplace_back(engine::BindingRow{static_cast<engine::RowKind>(kind - 1), static_cast<int>(joint)});
    }
  }
  if ((flags & 2) != 0) {
    const uint32_t rows = in.u32();
    const uint32_t cols = in.u32();
    p.control = read_matrix(in, rows, cols);
  }
  if (!in.done()) throw std::invalid_argument("profile bytes: trailing data");
  return p;
}

}  // namespace optrack::api
