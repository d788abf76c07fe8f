// A streamed trajectory download is the same bytes as the one-piece body, for JSON and CSV,
// with and without torques, empty or not, whatever the piece size.
#include <gtest/gtest.h>

#include <cmath>

#include "optrack/api/problem_json.hpp"

namespace {

using optrack::api::TrajectoryStream;

optrack::engine::Trajectory trajectory(int samples, int dof, bool torques) {
  optrack::engine::Trajectory tr;
  tr.q.resize(samples, dof);
  tr.qd.resize(samples, dof);
  tr.qdd.resize(samples, dof);
  if (torques) tr.tau.resize(samples, dof);
  for (int i = 0; i < samples; ++i) {
    tr.t.push_back(0.004 * i);
    for (int j = 0; j < dof; ++j) {
      tr.q(i, j) = std::sin(0.01 * i + j) / 3.0;
      tr.qd(i, j) = std::cos(0.01 * i - j) * 1e-7;
      tr.qdd(i, j) = -1.0 / (i + j + 1.0);
      if (torques) tr.tau(i, j) = 123.456789012345 * j - i;
    }
  }
  return tr;
}

std::string all(TrajectoryStream s, std::size_t* pieces = nullptr) {
  std::string out, piece;
  std::size_t n = 0;
  while (!(piece = s.next()).empty()) {
    out += piece;
    ++n;
  }
  if (pieces) *pieces = n;
  return out;
}

TEST(TrajectoryStream, PiecesAreTheOnePieceBody) {
  for (const int samples : {0, 1, 999, 1000, 1001, 2500}) {
    for (const bool torques : {false, true}) {
      const auto tr = trajectory(samples, 3, torques);
      for (const std::size_t rows : {std::size_t(1), std::size_t(7), std::size_t(1000)}) {
        EXPECT_EQ(all(TrajectoryStream(tr, 0.004, TrajectoryStream::Format::kJson, rows)),
                  optrack::api::trajectory_json(tr, 0.004).dump())
            << samples << " samples, torques " << torques << ", rows " << rows;
        EXPECT_EQ(all(TrajectoryStream(tr, 0.004, TrajectoryStream::Format::kCsv, rows)),
                  optrack::api::trajectory_csv(tr))
            << samples << " samples, torques " << torques << ", rows " << rows;
      }
    }
  }
}

TEST(TrajectoryStream, NoPieceHoldsMoreThanItsRows) {
  const auto tr = trajectory(5000, 6, true);
  std::size_t pieces = 0;
  (void)all(TrajectoryStream(tr, 0.004, TrajectoryStream::Format::kCsv, 1000), &pieces);
  EXPECT_EQ(pieces, 5u);
  TrajectoryStream json(tr, 0.004, TrajectoryStream::Format::kJson, 1000);
  std::string piece;
  std::size_t largest = 0;
  while (!(piece = json.next()).empty()) largest = std::max(largest, piece.size());
  // A thousand rows of six numbers, well under the whole body.
  EXPECT_LT(largest, optrack::api::trajectory_json(tr, 0.004).dump().size() / 4);
}

}  // namespace
