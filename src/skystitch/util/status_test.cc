#include "skystitch/util/status.h"

#include <gtest/gtest.h>

namespace skystitch {
namespace {

TEST(Result, HoldsValueOrError) {
  Result<int> good(42);
  ASSERT_TRUE(good.ok());
  EXPECT_EQ(*good, 42);
  EXPECT_TRUE(good.status().ok());

  Result<int> bad(Status::error("file x.csv: line 3: bad lat_deg"));
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message(), "file x.csv: line 3: bad lat_deg");
  EXPECT_THROW(bad.value(), std::logic_error);
  EXPECT_THROW(Result<int>{Status()}, std::logic_error);
}

}  // namespace
}  // namespace skystitch
