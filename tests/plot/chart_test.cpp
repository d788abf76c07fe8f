// The SVG chart writer (plot/chart.hpp): ticks, escaping, non-finite values, downsampling,
// well-formed XML, determinism and size.
#include "optrack/plot/chart.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "../common/xml_check.hpp"

namespace optrack::plot {
namespace {

using optrack::testing::parses_as_xml;

Figure two_panels(std::size_t n) {
  Figure f;
  f.title = "A & B <test> \"quoted\"";
  f.x_label = "s [-]";
  Panel a;
  a.y_label = "ṡ [1/s]";
  Series s;
  s.label = "data";
  for (std::size_t i = 0; i < n; ++i) {
    const double x = static_cast<double>(i) / static_cast<double>(n - 1);
    s.x.push_back(x);
    s.y.push_back(std::sin(40 * x) + (i == n / 3 ? 5.0 : 0.0));
  }
  a.series.push_back(s);
  a.series.push_back(horizontal_limit("limit", 2.0, 0.0, 1.0));
  Panel b = a;
  b.y_label = "s̈ [1/s²]";
  f.panels = {a, b};
  return f;
}

TEST(NiceTicks, StepsAreOneTwoOrFiveTimesAPowerOfTen) {
  for (const auto& [lo, hi] : std::vector<std::pair<double, double>>{
           {0, 1}, {0, 7.3}, {-18, 15}, {0.001, 0.0047}, {-1e-5, 3e-5}, {120, 480}, {0, 1e6}}) {
    const auto t = nice_ticks(lo, hi, 6);
    ASSERT_GE(t.size(), 3u) << lo << " " << hi;
    EXPECT_LE(t.front(), lo + 1e-12);
    EXPECT_GE(t.back(), hi - 1e-12);
    const double step = t[1] - t[0];
    const double mantissa = step / std::pow(10.0, std::floor(std::log10(step) + 1e-9));
    EXPECT_TRUE(std::abs(mantissa - 1) < 1e-6 || std::abs(mantissa - 2) < 1e-6 || std::abs(mantissa - 5) < 1e-6)
        << "step " << step;
    EXPECT_LE(t.size(), 13u);
  }
  EXPECT_EQ(nice_ticks(0, 1, 5), (std::vector<double>{0, 0.2, 0.4, 0.6, 0.8, 1.0}));
  EXPECT_EQ(nice_ticks(-18, 15, 6), (std::vector<double>{-20, -10, 0, 10, 20}));
  EXPECT_EQ(nice_ticks(0.1, 0.7, 6), (std::vector<double>{0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7}));
  // A degenerate range still gives an axis.
  EXPECT_GE(nice_ticks(3, 3).size(), 2u);
}

TEST(TickLabel, DecimalsFollowTheStepAndNoMinusZero) {
  EXPECT_EQ(tick_label(0.4, 0.2), "0.4");
  EXPECT_EQ(tick_label(15, 5), "15");
  EXPECT_EQ(tick_label(-1e-17, 0.1), "0.0");
  EXPECT_EQ(tick_label(0.0025, 0.0005), "0.0025");
}

TEST(XmlEscape, EscapesTheFiveAndDropsControlCharacters) {
  EXPECT_EQ(xml_escape("a<b>&\"c\"'d'"), "a&lt;b&gt;&amp;&quot;c&quot;&apos;d&apos;");
  EXPECT_EQ(xml_escape(std::string("x\x01y\tz")), "xy\tz");
  EXPECT_EQ(xml_escape("τ₁ [N·m]"), "τ₁ [N·m]");
}

TEST(Downsample, KeepsEveryExtremeOfEachPixelColumn) {
  std::vector<double> x, y;
  const std::size_t n = 20000;
  for (std::size_t i = 0; i < n; ++i) {
    x.push_back(static_cast<double>(i) / (n - 1));
    y.push_back(std::sin(0.37 * static_cast<double>(i)));
  }
  y[12345] = 9.0;   // a spike
  y[777] = -7.0;
  const auto keep = downsample(x, y, 0.0, 1.0, 800);
  EXPECT_LE(keep.size(), 4u * 800u + 8u);
  EXPECT_TRUE(std::find(keep.begin(), keep.end(), 12345u) != keep.end());
  EXPECT_TRUE(std::find(keep.begin(), keep.end(), 777u) != keep.end());
  EXPECT_EQ(keep.front(), 0u);
  EXPECT_EQ(keep.back(), n - 1);
  EXPECT_TRUE(std::is_sorted(keep.begin(), keep.end()));
  // Few points: all of them.
  EXPECT_EQ(downsample({0, 1, 2}, {1, 2, 3}, 0, 2, 800).size(), 3u);
}

TEST(RenderSvg, IsWellFormedXmlWithTitleViewBoxAndEscapedText) {
  const std::string svg = render_svg(two_panels(500));
  EXPECT_TRUE(parses_as_xml(svg));
  EXPECT_NE(svg.find("viewBox=\"0 0 900 "), std::string::npos);
  EXPECT_NE(svg.find("width=\"900\""), std::string::npos);
  EXPECT_NE(svg.find("<title>A &amp; B &lt;test&gt; &quot;quoted&quot;</title>"), std::string::npos);
  EXPECT_NE(svg.find("font-family=\"sans-serif\""), std::string::npos);
  EXPECT_NE(svg.find("ṡ [1/s]"), std::string::npos);
  EXPECT_NE(svg.find("stroke-dasharray"), std::string::npos);  // the limit line
  // No text smaller than 12 px.
  for (std::size_t at = svg.find("font-size=\""); at != std::string::npos; at = svg.find("font-size=\"", at + 1)) {
    EXPECT_GE(std::atoi(svg.c_str() + at + 11), 12);
  }
}

TEST(RenderSvg, NonFiniteValuesBreakTheLineAndNeverReachTheDocument) {
  Figure f;
  f.title = "gaps";
  f.x_label = "t [s]";
  Panel p;
  p.y_label = "y [m]";
  Series s;
  s.label = "with gaps";
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  s.x = {0, 1, 2, 3, 4, 5, 6};
  s.y = {0, 1, nan, 3, 4, inf, 6};
  p.series.push_back(s);
  f.panels.push_back(p);
  const std::string svg = render_svg(f);
  EXPECT_TRUE(parses_as_xml(svg));
  EXPECT_EQ(svg.find("nan"), std::string::npos);
  EXPECT_EQ(svg.find("inf"), std::string::npos);
  // Three runs: [0, 1], [3, 4], [6] (a lone point).
  const auto path = svg.find("<path d=\"M");
  ASSERT_NE(path, std::string::npos);
  const auto end = svg.find('"', path + 9);
  const std::string d = svg.substr(path + 9, end - path - 9);
  EXPECT_EQ(std::count(d.begin(), d.end(), 'M'), 3) << d;
}

TEST(RenderSvg, IsDeterministicAndSmallForLongSeries) {
  const std::string a = render_svg(two_panels(20000)), b = render_svg(two_panels(20000));
  EXPECT_EQ(a, b);
  EXPECT_LT(a.size(), 150u * 1024u) << a.size();
  EXPECT_TRUE(parses_as_xml(a));
}

TEST(RenderSvg, EqualAspectPanelsKeepTheScale) {
  Figure f;
  f.title = "circle";
  Panel p;
  p.equal_aspect = true;
  p.y_label = "y [mm]";
  p.x_label = "x [mm]";
  Series s;
  s.label = "circle";
  for (int k = 0; k <= 100; ++k) {
    s.x.push_back(100 * std::cos(k * 0.0628318530718));
    s.y.push_back(50 + 100 * std::sin(k * 0.0628318530718));
  }
  p.series.push_back(s);
  Arrows a;
  a.label = "force";
  a.x = {0};
  a.y = {50};
  a.dx = {10};
  a.dy = {10};
  p.arrows.push_back(a);
  f.panels.push_back(p);
  const std::string svg = render_svg(f);
  EXPECT_TRUE(parses_as_xml(svg));
  // The clip rectangle is the plot area: its width / height equals the data's x / y span ratio
  // of the shown ranges; a circle spans equal pixels both ways. Check through the path's extent.
  const auto at = svg.find("<path d=\"M");
  ASSERT_NE(at, std::string::npos);
  const std::string d = svg.substr(at + 9, svg.find('"', at + 9) - at - 9);
  double xmin = 1e9, xmax = -1e9, ymin = 1e9, ymax = -1e9;
  for (std::size_t i = 0; i < d.size();) {
    while (i < d.size() && !(std::isdigit(static_cast<unsigned char>(d[i])) || d[i] == '-')) ++i;
    if (i >= d.size()) break;
    char* e = nullptr;
    const double x = std::strtod(d.c_str() + i, &e);
    i = static_cast<std::size_t>(e - d.c_str()) + 1;
    const double y = std::strtod(d.c_str() + i, &e);
    i = static_cast<std::size_t>(e - d.c_str());
    xmin = std::min(xmin, x), xmax = std::max(xmax, x), ymin = std::min(ymin, y), ymax = std::max(ymax, y);
  }
  EXPECT_NEAR((xmax - xmin) / (ymax - ymin), 1.0, 0.02);
}

}  // namespace
}  // namespace optrack::plot
