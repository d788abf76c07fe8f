#pragma once
// A small SVG chart writer (docs/architecture.md §1, layer plot): line charts of one or more
// stacked panels that share their x axis (optionally in two columns), equal-aspect x-y plots,
// dashed limit lines and arrows. Okabe-Ito colours, 12 px and larger text at the native 900 px
// width, one legend above the plot areas. Output is deterministic: the same figure gives the
// same bytes. No I/O: the caller writes the string where it wants.
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace optrack::plot {

/// Okabe-Ito colours in the order series take them (yellow, too light on white, left out).
/// Index kLimitColour is black, for limit lines.
inline constexpr const char* kPalette[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7",
                                           "#E69F00", "#56B4E9", "#000000"};
inline constexpr int kLimitColour = 6;

enum class LineStyle { kSolid, kDashed, kDotted };

/// A polyline in data units. Non-finite points break the line.
struct Series {
  std::string label;           ///< legend text; empty: no legend entry
  std::vector<double> x, y;
  int colour = 0;              ///< index into kPalette
  LineStyle style = LineStyle::kSolid;
  double width_px = 2.0;
  /// Limit lines are drawn after every data series, so that data never hides them.
  bool limit = false;
  /// Draw the points as small dots instead of a line.
  bool markers = false;
};

/// A dashed limit line from x0 to x1 at y (a constant limit).
Series horizontal_limit(std::string label, double y, double x0, double x1);
/// A limit that varies along x (e.g. the maximum-velocity curve), dashed black.
Series curve_limit(std::string label, std::vector<double> x, std::vector<double> y);

/// Arrows from (x, y) along (dx, dy), both in data units (an equal-aspect panel keeps their
/// directions true).
struct Arrows {
  std::string label;
  std::vector<double> x, y, dx, dy;
  int colour = 1;
};

struct Panel {
  std::string y_label;  ///< with its unit, e.g. "τ₁ [N·m]"
  std::vector<Series> series;
  std::vector<Arrows> arrows;
  /// Fixed y range (else from the data and the limits, with nice ticks).
  std::optional<double> y_min, y_max;
  /// Equal scales on x and y (paths in the plane); the panel's height follows the data.
  bool equal_aspect = false;
  /// Height of the plot area [px] (equal-aspect panels choose their own within bounds).
  int height_px = 260;
  /// Whether limit series widen the y range (false: the range is the data's, and a limit far
  /// outside it is clipped).
  bool limits_in_range = true;
  /// An x axis of its own (range from its data, labels shown) instead of the column's shared
  /// one; equal-aspect panels always have their own. Its label, if not the figure's.
  bool own_x = false;
  std::string x_label;
};

struct Figure {
  std::string title;
  std::string x_label;  ///< with its unit, e.g. "s [-]"
  std::vector<Panel> panels;
  int width_px = 900;
  /// Panels per row (1 to 3); panels are placed row by row.
  int columns = 1;
  /// Fixed x range (else from the data).
  std::optional<double> x_min, x_max;
  /// A line of smaller text under the title (what is shown, the source).
  std::string subtitle;
};

/// The figure as a complete SVG document (viewBox, width, height, <title>).
std::string render_svg(const Figure& figure);

// --- the pieces, public for the tests ---------------------------------------------------------

/// Ticks at 1, 2 or 5 times a power of ten covering [lo, hi] with about `target` intervals;
/// the first tick <= lo and the last >= hi (the axis is extended to them).
std::vector<double> nice_ticks(double lo, double hi, int target = 6);
/// A tick label: as few decimals as the step needs, no "-0".
std::string tick_label(double value, double step);
/// &, <, >, " and ' as entities; control characters other than tab and newline dropped.
std::string xml_escape(std::string_view text);
/// Indices of the points to draw of a polyline of `x` between x0 and x1 over `columns` pixel
/// columns: all of them when there are few, else per column the first, the smallest y, the
/// largest y and the last (in order), so that the drawn envelope is the data's. Non-finite
/// points are kept (they break the line).
std::vector<std::size_t> downsample(const std::vector<double>& x, const std::vector<double>& y, double x0,
                                    double x1, int columns);

}  // namespace optrack::plot
