#pragma once
// EXPECT that fn() throws std::invalid_argument whose message mentions `fragment`.
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

namespace optrack::testing {

template <typename Fn>
void expect_invalid(Fn&& fn, const std::string& fragment) {
  try {
    fn();
    ADD_FAILURE() << "no exception; expected one mentioning '" << fragment << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

}  // namespace optrack::testing
