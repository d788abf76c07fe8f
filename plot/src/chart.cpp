#include "optrack/plot/chart.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <utility>

namespace optrack::plot {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Layout [px] at the native width (text sizes: docs/api.md, "Plots").
constexpr int kTitlePx = 20, kSubtitlePx = 14, kLabelPx = 15, kTickPx = 13, kLegendPx = 14;
constexpr int kMarginLeft = 88, kMarginRight = 20, kRowGap = 16, kLegendRow = 24;
constexpr int kBottom = 62;  // x tick labels and the x label under the last row
constexpr int kColumnGap = 8;

std::string px(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  std::string s = buf;
  if (s == "-0.0") s = "0.0";
  return s;
}

std::string num(int v) { return std::to_string(v); }

// Text width estimate for layout (sans-serif, average glyph ~0.56 em; UTF-8 continuation bytes
// are not glyphs of their own).
double text_width(std::string_view s, double font_px) {
  int glyphs = 0;
  for (unsigned char c : s) {
    if ((c & 0xC0) != 0x80) ++glyphs;
  }
  return 0.56 * font_px * glyphs;
}

const char* dash_of(LineStyle style) {
  switch (style) {
    case LineStyle::kDashed: return "9 5";
    case LineStyle::kDotted: return "2 4";
    case LineStyle::kSolid: break;
  }
  return nullptr;
}

const char* colour_of(int c) {
  const int n = static_cast<int>(std::size(kPalette));
  return kPalette[((c % n) + n) % n];
}

struct Range {
  double lo = kInf, hi = -kInf;
  void add(double v) {
    if (std::isfinite(v)) {
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  bool empty() const { return !(lo <= hi); }
};

// A data range made drawable: non-empty, not degenerate, padded a little.
void settle(Range& r, double pad_fraction) {
  if (r.empty()) {
    r.lo = 0.0;
    r.hi = 1.0;
    return;
  }
  if (r.hi - r.lo <= 1e-12 * std::max(1.0, std::abs(r.hi))) {
    const double d = std::max(std::abs(r.hi) * 0.1, 1e-9);
    r.lo -= d;
    r.hi += d;
    return;
  }
  const double pad = pad_fraction * (r.hi - r.lo);
  r.lo -= pad;
  r.hi += pad;
}

struct Axis {
  double lo = 0, hi = 1;       // data range shown
  double p0 = 0, p1 = 1;       // pixel positions of lo and hi
  std::vector<double> ticks;
  double step = 1;
  double map(double v) const { return p0 + (v - lo) / (hi - lo) * (p1 - p0); }
};

Axis make_axis(Range r, double p0, double p1, bool extend_to_ticks, int target) {
  Axis a;
  a.ticks = nice_ticks(r.lo, r.hi, target);
  a.step = a.ticks.size() >= 2 ? a.ticks[1] - a.ticks[0] : 1.0;
  if (extend_to_ticks && a.ticks.size() >= 2) {
    a.lo = a.ticks.front();
    a.hi = a.ticks.back();
  } else {
    a.lo = r.lo;
    a.hi = r.hi;
    std::vector<double> inside;
    for (double t : a.ticks) {
      if (t >= a.lo - 1e-9 * a.step && t <= a.hi + 1e-9 * a.step) inside.push_back(t);
    }
    a.ticks = std::move(inside);
  }
  a.p0 = p0;
  a.p1 = p1;
  return a;
}

void series_range(const Series& s, Range& x, Range& y) {
  for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
    if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) {
      x.add(s.x[i]);
      y.add(s.y[i]);
    }
  }
}

void panel_range(const Panel& p, Range& x, Range& y) {
  for (const auto& s : p.series) {
    if (s.limit && !p.limits_in_range) {
      Range ignored;
      series_range(s, x, ignored);
    } else {
      series_range(s, x, y);
    }
  }
  for (const auto& a : p.arrows) {
    for (std::size_t i = 0; i < a.x.size(); ++i) {
      x.add(a.x[i]);
      y.add(a.y[i]);
      if (i < a.dx.size() && i < a.dy.size()) {
        x.add(a.x[i] + a.dx[i]);
        y.add(a.y[i] + a.dy[i]);
      }
    }
  }
}

struct LegendEntry {
  std::string label;
  int colour;
  LineStyle style;
  bool arrow;
};

std::vector<LegendEntry> legend_entries(const Figure& f) {
  std::vector<LegendEntry> out;
  auto add = [&](const std::string& label, int colour, LineStyle style, bool arrow) {
    if (label.empty()) return;
    for (const auto& e : out) {
      if (e.label == label) return;
    }
    out.push_back({label, colour, style, arrow});
  };
  for (const auto& p : f.panels) {
    for (const auto& s : p.series) add(s.label, s.colour, s.style, false);
    for (const auto& a : p.arrows) add(a.label, a.colour, LineStyle::kSolid, true);
  }
  return out;
}

// Legend rows: each entry is a 30 px line sample, a gap and its text.
std::vector<std::vector<std::pair<LegendEntry, double>>> legend_rows(const std::vector<LegendEntry>& entries,
                                                                     double width) {
  std::vector<std::vector<std::pair<LegendEntry, double>>> rows(1);
  double at = 0;
  for (const auto& e : entries) {
    const double w = 30 + 6 + text_width(e.label, kLegendPx) + 22;
    if (at > 0 && at + w > width) {
      rows.emplace_back();
      at = 0;
    }
    rows.back().push_back({e, at});
    at += w;
  }
  if (rows.back().empty()) rows.pop_back();
  return rows;
}

void line_attrs(std::string& out, const char* colour, double width, LineStyle style) {
  out += " fill=\"none\" stroke=\"";
  out += colour;
  out += "\" stroke-width=\"" + px(width) + "\" stroke-linejoin=\"round\"";
  if (const char* d = dash_of(style)) {
    out += " stroke-dasharray=\"";
    out += d;
    out += "\"";
  }
}

void draw_series(std::string& out, const Series& s, const Axis& ax, const Axis& ay) {
  const int columns = static_cast<int>(std::abs(ax.p1 - ax.p0));
  const std::size_t n = std::min(s.x.size(), s.y.size());
  const std::vector<double> x(s.x.begin(), s.x.begin() + static_cast<std::ptrdiff_t>(n));
  const std::vector<double> y(s.y.begin(), s.y.begin() + static_cast<std::ptrdiff_t>(n));
  const auto keep = downsample(x, y, ax.lo, ax.hi, std::max(columns, 1));
  if (s.markers) {
    out += "<g fill=\"";
    out += colour_of(s.colour);
    out += "\">";
    for (std::size_t i : keep) {
      if (!std::isfinite(x[i]) || !std::isfinite(y[i])) continue;
      out += "<circle cx=\"" + px(ax.map(x[i])) + "\" cy=\"" + px(ay.map(y[i])) + "\" r=\"2.5\"/>";
    }
    out += "</g>\n";
    return;
  }
  // One "M x,yLx,y x,y ..." per finite run; a lone point is a zero-length segment.
  std::string d;
  std::size_t run = 0;  // points in the current run
  for (std::size_t i : keep) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) {
      if (run == 1) d += "h0";
      run = 0;
      continue;
    }
    // Far outside the plot area (a fixed range): clamp, the clip path hides the rest.
    const std::string p = px(std::clamp(ax.map(x[i]), -1e5, 1e5)) + "," + px(std::clamp(ay.map(y[i]), -1e5, 1e5));
    d += run == 0 ? "M" + p : (run == 1 ? "L" + p : " " + p);
    ++run;
  }
  if (run == 1) d += "h0";
  const std::string& clean = d;
  if (clean.empty()) return;
  out += "<path d=\"" + clean + "\"";
  line_attrs(out, colour_of(s.colour), s.width_px, s.style);
  out += "/>\n";
}

void draw_arrows(std::string& out, const Arrows& a, const Axis& ax, const Axis& ay) {
  const char* c = colour_of(a.colour);
  out += "<g stroke=\"";
  out += c;
  out += "\" fill=\"";
  out += c;
  out += "\" stroke-width=\"1.5\">";
  for (std::size_t i = 0; i < a.x.size() && i < a.y.size() && i < a.dx.size() && i < a.dy.size(); ++i) {
    if (!std::isfinite(a.x[i]) || !std::isfinite(a.y[i]) || !std::isfinite(a.dx[i]) || !std::isfinite(a.dy[i])) {
      continue;
    }
    const double x0 = ax.map(a.x[i]), y0 = ay.map(a.y[i]);
    const double x1 = ax.map(a.x[i] + a.dx[i]), y1 = ay.map(a.y[i] + a.dy[i]);
    const double len = std::hypot(x1 - x0, y1 - y0);
    if (!(len > 1.0)) continue;
    const double ux = (x1 - x0) / len, uy = (y1 - y0) / len;
    const double head = std::min(8.0, 0.45 * len);
    const double bx = x1 - head * ux, by = y1 - head * uy;
    out += "<line x1=\"" + px(x0) + "\" y1=\"" + px(y0) + "\" x2=\"" + px(bx) + "\" y2=\"" + px(by) + "\"/>";
    out += "<path stroke=\"none\" d=\"M" + px(x1) + "," + px(y1) + "L" + px(bx - 0.4 * head * uy) + "," +
           px(by + 0.4 * head * ux) + " " + px(bx + 0.4 * head * uy) + "," + px(by - 0.4 * head * ux) + "Z\"/>";
  }
  out += "</g>\n";
}

void text(std::string& out, double x, double y, int size, const char* anchor, std::string_view s,
          const char* extra = "") {
  out += "<text x=\"" + px(x) + "\" y=\"" + px(y) + "\" font-size=\"" + num(size) + "\"";
  if (anchor) {
    out += " text-anchor=\"";
    out += anchor;
    out += "\"";
  }
  out += extra;
  out += ">" + xml_escape(s) + "</text>\n";
}

}  // namespace

Series horizontal_limit(std::string label, double y, double x0, double x1) {
  Series s;
  s.label = std::move(label);
  s.x = {x0, x1};
  s.y = {y, y};
  s.colour = kLimitColour;
  s.style = LineStyle::kDashed;
  s.width_px = 1.6;
  s.limit = true;
  return s;
}

Series curve_limit(std::string label, std::vector<double> x, std::vector<double> y) {
  Series s;
  s.label = std::move(label);
  s.x = std::move(x);
  s.y = std::move(y);
  s.colour = kLimitColour;
  s.style = LineStyle::kDashed;
  s.width_px = 1.6;
  s.limit = true;
  return s;
}

std::vector<double> nice_ticks(double lo, double hi, int target) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) return {0.0, 1.0};
  if (hi < lo) std::swap(lo, hi);
  if (hi - lo <= 0.0) {
    const double d = lo == 0.0 ? 1.0 : std::abs(lo) * 0.1;
    lo -= d;
    hi += d;
  }
  target = std::max(target, 1);
  const double raw = (hi - lo) / target;
  int e = static_cast<int>(std::floor(std::log10(raw)));
  double m = 10.0;
  for (const double c : {1.0, 2.0, 5.0, 10.0}) {
    if (c * std::pow(10.0, e) >= raw * (1 - 1e-9)) {
      m = c;
      break;
    }
  }
  if (m == 10.0) {
    m = 1.0;
    ++e;
  }
  // A tick is i * m * 10^e, written so that it is the double nearest the decimal value
  // (0.6, not 3 * 0.2 = 0.6000000000000001).
  const double p10 = std::pow(10.0, std::abs(e));
  const auto tick = [&](long i) { return e >= 0 ? static_cast<double>(i) * m * p10 : static_cast<double>(i) * m / p10; };
  const double step = tick(1);
  const long first = static_cast<long>(std::floor(lo / step + 1e-9));
  const long last = static_cast<long>(std::ceil(hi / step - 1e-9));
  std::vector<double> t;
  for (long i = first; i <= last && i - first < 1000; ++i) t.push_back(tick(i));
  return t;
}

std::string tick_label(double value, double step) {
  if (std::abs(value) < 1e-12 * std::max(1.0, std::abs(step))) value = 0.0;
  char buf[48];
  const double mag = std::abs(step) > 0 ? std::floor(std::log10(std::abs(step)) + 1e-9) : 0.0;
  if (std::abs(value) >= 1e6 || (mag < -5 && value != 0.0)) {
    std::snprintf(buf, sizeof buf, "%.3g", value);
  } else {
    const int decimals = static_cast<int>(std::max(0.0, -mag));
    std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  }
  std::string s = buf;
  if (s.starts_with("-") && s.find_first_not_of("-0.") == std::string::npos) s.erase(0, 1);
  return s;
}

std::string xml_escape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\n') break;  // not allowed in XML 1.0
        out += c;
    }
  }
  return out;
}

std::vector<std::size_t> downsample(const std::vector<double>& x, const std::vector<double>& y, double x0,
                                    double x1, int columns) {
  const std::size_t n = std::min(x.size(), y.size());
  std::vector<std::size_t> keep;
  if (n <= 4 * static_cast<std::size_t>(std::max(columns, 1)) || !(x1 > x0)) {
    keep.resize(n);
    for (std::size_t i = 0; i < n; ++i) keep[i] = i;
    return keep;
  }
  auto column = [&](double v) {
    return static_cast<long>(std::floor((v - x0) / (x1 - x0) * columns));
  };
  std::size_t i = 0;
  while (i < n) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) {
      keep.push_back(i++);
      continue;
    }
    // A run of consecutive finite points in one pixel column.
    const long c = column(x[i]);
    std::size_t j = i, lo = i, hi = i;
    while (j + 1 < n && std::isfinite(x[j + 1]) && std::isfinite(y[j + 1]) && column(x[j + 1]) == c) {
      ++j;
      if (y[j] < y[lo]) lo = j;
      if (y[j] > y[hi]) hi = j;
    }
    std::size_t pick[4] = {i, std::min(lo, hi), std::max(lo, hi), j};
    for (std::size_t k : pick) {
      if (keep.empty() || keep.back() != k) keep.push_back(k);
    }
    i = j + 1;
  }
  return keep;
}

std::string render_svg(const Figure& f) {
  const int columns = std::clamp(f.columns, 1, 3);
  const int W = std::max(f.width_px, 300);
  const int col_w = (W - kMarginRight - (columns - 1) * kColumnGap) / columns;
  const double plot_w = col_w - kMarginLeft;  // each column: y labels, then its plot area

  // Heights: title, subtitle, legend, then rows of panels.
  const auto entries = legend_entries(f);
  const auto rows_of_legend = legend_rows(entries, W - kMarginLeft - kMarginRight);
  double top = 12 + kTitlePx + 8;
  if (!f.subtitle.empty()) top += kSubtitlePx + 6;
  const double legend_top = top;
  top += static_cast<double>(rows_of_legend.size()) * kLegendRow + 6;

  // x ranges: per column over its panels (shared x), unless fixed; equal-aspect panels own theirs.
  const int np = static_cast<int>(f.panels.size());
  std::vector<Range> col_x(static_cast<std::size_t>(columns));
  for (int i = 0; i < np; ++i) {
    if (f.panels[i].equal_aspect || f.panels[i].own_x) continue;
    Range dummy;
    panel_range(f.panels[i], col_x[i % columns], dummy);
  }
  for (auto& r : col_x) {
    if (f.x_min) r.lo = *f.x_min;
    if (f.x_max) r.hi = *f.x_max;
    settle(r, 0.0);
  }

  struct Placed {
    Axis ax, ay;
    double top = 0, height = 0, left = 0;
    bool bottom_row = false;
  };
  std::vector<Placed> placed(static_cast<std::size_t>(np));
  const int rows = (np + columns - 1) / columns;
  double y_at = top;
  for (int r = 0; r < rows; ++r) {
    double row_h = 0;
    for (int c = 0; c < columns; ++c) {
      const int i = r * columns + c;
      if (i >= np) break;
      const Panel& p = f.panels[i];
      Placed& pl = placed[i];
      pl.left = c * (col_w + kColumnGap) + kMarginLeft;
      Range xr, yr;
      panel_range(p, xr, yr);
      if (p.equal_aspect) {
        settle(xr, 0.06);
        settle(yr, 0.06);
        // Height from the aspect, within bounds; the shorter side's range then grows.
        double h = plot_w * (yr.hi - yr.lo) / (xr.hi - xr.lo);
        h = std::clamp(h, 260.0, 620.0);
        const double scale = std::min(plot_w / (xr.hi - xr.lo), h / (yr.hi - yr.lo));
        const double cx = 0.5 * (xr.lo + xr.hi), cy = 0.5 * (yr.lo + yr.hi);
        xr = {cx - 0.5 * plot_w / scale, cx + 0.5 * plot_w / scale};
        yr = {cy - 0.5 * h / scale, cy + 0.5 * h / scale};
        pl.height = h;
        pl.ax = make_axis(xr, pl.left, pl.left + plot_w, false, 8);
        pl.ay = make_axis(yr, y_at + h, y_at, false, std::max(3, static_cast<int>(h / 70)));
      } else {
        if (p.y_min) yr.lo = *p.y_min;
        if (p.y_max) yr.hi = *p.y_max;
        settle(yr, p.y_min || p.y_max ? 0.0 : 0.04);
        pl.height = p.height_px;
        Range own = xr;
        settle(own, 0.0);
        pl.ax = make_axis(p.own_x ? own : col_x[c], pl.left, pl.left + plot_w, false, columns == 1 ? 10 : 5);
        const int target = std::max(4, p.height_px / 40);
        pl.ay = make_axis(yr, y_at + p.height_px, y_at, !(p.y_min || p.y_max), target);
      }
      pl.top = y_at;
      row_h = std::max(row_h, pl.height);
    }
    for (int c = 0; c < columns; ++c) {
      const int i = r * columns + c;
      // The last panel of each column shows the x tick labels.
      if (i < np) placed[i].bottom_row = (i + columns >= np) || f.panels[i].equal_aspect || f.panels[i].own_x;
    }
    bool labelled = false;  // a row with x labels of its own needs room for them
    for (int c = 0; c < columns && r * columns + c < np; ++c) {
      labelled |= placed[r * columns + c].bottom_row;
    }
    y_at += row_h + (r + 1 < rows ? kRowGap + (labelled ? kBottom - 4 : 0) : 0);
  }
  const int H = static_cast<int>(std::ceil(y_at + kBottom));

  std::string out;
  out.reserve(64 * 1024);
  out += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  out += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + num(W) + "\" height=\"" + num(H) +
         "\" viewBox=\"0 0 " + num(W) + " " + num(H) + "\" font-family=\"sans-serif\" font-size=\"" +
         num(kTickPx) + "\" fill=\"#222\">\n";
  out += "<title>" + xml_escape(f.title) + "</title>\n";
  out += "<rect width=\"" + num(W) + "\" height=\"" + num(H) + "\" fill=\"#fff\"/>\n";
  text(out, kMarginLeft, 12 + kTitlePx, kTitlePx, nullptr, f.title, " font-weight=\"bold\"");
  if (!f.subtitle.empty()) text(out, kMarginLeft, 12 + kTitlePx + 6 + kSubtitlePx, kSubtitlePx, nullptr, f.subtitle, " fill=\"#555\"");

  // Legend, above every plot area.
  for (std::size_t r = 0; r < rows_of_legend.size(); ++r) {
    const double cy = legend_top + static_cast<double>(r) * kLegendRow + kLegendRow / 2.0;
    for (const auto& [e, at] : rows_of_legend[r]) {
      const double x0 = kMarginLeft + at;
      if (e.arrow) {
        Arrows a;
        a.colour = e.colour;
        a.x = {x0};
        a.y = {cy};
        a.dx = {28};
        a.dy = {0};
        Axis id;
        id.lo = 0;
        id.hi = 1;
        id.p0 = 0;
        id.p1 = 1;
        draw_arrows(out, a, id, id);
      } else {
        out += "<line x1=\"" + px(x0) + "\" y1=\"" + px(cy) + "\" x2=\"" + px(x0 + 30) + "\" y2=\"" + px(cy) + "\"";
        line_attrs(out, colour_of(e.colour), e.style == LineStyle::kSolid ? 2.5 : 2.0, e.style);
        out += "/>\n";
      }
      text(out, x0 + 36, cy + kLegendPx * 0.35, kLegendPx, nullptr, e.label);
    }
  }

  for (int i = 0; i < np; ++i) {
    const Panel& p = f.panels[i];
    const Placed& pl = placed[i];
    const double x0 = pl.ax.p0, x1 = pl.ax.p1, y0 = pl.ay.p1, y1 = pl.ay.p0;  // y0 top, y1 bottom
    out += "<g>\n";
    out += "<clipPath id=\"clip" + num(i) + "\"><rect x=\"" + px(x0) + "\" y=\"" + px(y0) + "\" width=\"" +
           px(x1 - x0) + "\" height=\"" + px(y1 - y0) + "\"/></clipPath>\n";
    // Grid.
    out += "<g stroke=\"#dddddd\" stroke-width=\"1\">";
    for (double t : pl.ax.ticks) {
      const double X = pl.ax.map(t);
      out += "<line x1=\"" + px(X) + "\" y1=\"" + px(y0) + "\" x2=\"" + px(X) + "\" y2=\"" + px(y1) + "\"/>";
    }
    for (double t : pl.ay.ticks) {
      const double Y = pl.ay.map(t);
      out += "<line x1=\"" + px(x0) + "\" y1=\"" + px(Y) + "\" x2=\"" + px(x1) + "\" y2=\"" + px(Y) + "\"/>";
    }
    out += "</g>\n";
    out += "<g clip-path=\"url(#clip" + num(i) + ")\">\n";
    for (const auto& s : p.series) {
      if (!s.limit) draw_series(out, s, pl.ax, pl.ay);
    }
    for (const auto& a : p.arrows) draw_arrows(out, a, pl.ax, pl.ay);
    for (const auto& s : p.series) {
      if (s.limit) draw_series(out, s, pl.ax, pl.ay);
    }
    out += "</g>\n";
    out += "<rect x=\"" + px(x0) + "\" y=\"" + px(y0) + "\" width=\"" + px(x1 - x0) + "\" height=\"" + px(y1 - y0) +
           "\" fill=\"none\" stroke=\"#444\" stroke-width=\"1\"/>\n";
    for (double t : pl.ay.ticks) {
      text(out, x0 - 6, pl.ay.map(t) + kTickPx * 0.35, kTickPx, "end", tick_label(t, pl.ay.step));
    }
    if (pl.bottom_row) {
      for (double t : pl.ax.ticks) {
        text(out, pl.ax.map(t), y1 + kTickPx + 5, kTickPx, "middle", tick_label(t, pl.ax.step));
      }
      text(out, 0.5 * (x0 + x1), y1 + kTickPx + 10 + kLabelPx, kLabelPx, "middle",
           p.x_label.empty() ? f.x_label : p.x_label);
    }
    const double ly = 0.5 * (y0 + y1), lx = x0 - kMarginLeft + 4 + kLabelPx;
    out += "<text x=\"" + px(lx) + "\" y=\"" + px(ly) + "\" font-size=\"" + num(kLabelPx) +
           "\" text-anchor=\"middle\" transform=\"rotate(-90 " + px(lx) + " " + px(ly) + ")\">" +
           xml_escape(p.y_label) + "</text>\n";
    out += "</g>\n";
  }
  out += "</svg>\n";
  return out;
}

}  // namespace optrack::plot
