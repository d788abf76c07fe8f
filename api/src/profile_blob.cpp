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
  out += static_cast<char>(p.linear_x ? 1 : 0);
  for (const auto* v : {&p.s, &p.x, &p.u, &p.t}) put_doubles(out, v->data(), v->size());
  for (std::size_t r = 0; r < rows; ++r) {
    for (std::size_t c = 0; c < cols; ++c) {
      const double v = p.tau(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c));
      put_doubles(out, &v, 1);
    }
  }
  for (const auto& a : p.active) {
    out += static_cast<char>(a ? 1 + static_cast<int>(a->kind) : 0);
    put_u32(out, a ? static_cast<uint32_t>(a->joint) : 0u);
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
  const std::vector<double> tau = in.doubles(static_cast<std::size_t>(n[4]) * n[5]);
  p.tau.resize(n[4], n[5]);
  for (uint32_t r = 0; r < n[4]; ++r) {
    for (uint32_t c = 0; c < n[5]; ++c) p.tau(r, c) = tau[static_cast<std::size_t>(r) * n[5] + c];
  }
  p.active.reserve(n[6]);
  for (uint32_t i = 0; i < n[6]; ++i) {
    unsigned char kind = 0;
    in.take(&kind, 1);
    const uint32_t joint = in.u32();
    if (kind > 3) throw std::invalid_argument("profile bytes: unknown limit kind");
    if (kind == 0) {
      p.active.emplace_back(std::nullopt);
    } else {
      p.active.emplace_back(engine::BindingRow{static_cast<engine::RowKind>(kind - 1), static_cast<int>(joint)});
    }
  }
  if (!in.done()) throw std::invalid_argument("profile bytes: trailing data");
  return p;
}

}  // namespace optrack::api
