#include "skystitch/util/options.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

namespace skystitch {
namespace {

struct Inner {
  double radius_px = 10;
  OptionProblems check() const { return OptionProblems().in_range("radius_px", radius_px, 1.0, 100.0); }
};

struct Outer {
  int count = 3;
  double share = 0.5;
  Inner inner;
  OptionProblems check() const {
    return OptionProblems()
        .at_least("count", count, 1)
        .above_at_most("share", share, 0.0, 1.0)
        .nested("inner", inner.check());
  }
};

TEST(OptionProblems, ValidOptionsHaveNoProblems) {
  const OptionProblems p = Outer().check();
  EXPECT_TRUE(p.ok());
  EXPECT_TRUE(static_cast<bool>(p));
  EXPECT_EQ(p.message(), "");
  EXPECT_TRUE(p.status("stitch").ok());
}

TEST(OptionProblems, EachProblemNamesTheFieldItsValueAndItsRange) {
  Outer o;
  o.count = 0;
  o.share = 0.0;
  o.inner.radius_px = 250;
  const OptionProblems p = o.check();
  ASSERT_EQ(p.list().size(), 3u);
  EXPECT_FALSE(p);
  EXPECT_EQ(p.list()[0].text(), "count = 0: must be >= 1");
  EXPECT_EQ(p.list()[1].text(), "share = 0: must be in (0, 1]");
  EXPECT_EQ(p.list()[2].text(), "inner.radius_px = 250: must be in [1, 100]");
  EXPECT_EQ(p.status("stitch").message(),
            "stitch: invalid options: count = 0: must be >= 1; share = 0: must be in (0, 1]; inner.radius_px = 250: "
            "must be in [1, 100]");
}

TEST(OptionProblems, NotANumberFailsEveryBound) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  OptionProblems p;
  p.at_least("a", nan, 0.0).above("b", nan, 0.0).at_most("c", nan, 1.0).in_range("d", nan, 0.0, 1.0);
  ASSERT_EQ(p.list().size(), 4u);
  EXPECT_EQ(p.list()[0].value, "nan");
  Outer o;
  o.inner.radius_px = nan;
  EXPECT_FALSE(o.check());
}

TEST(OptionProblems, FreeRulesAndTextValues) {
  OptionProblems p;
  p.require(false, "preset", std::string(""), "must not be empty").require(true, "crf", 20, "unused");
  ASSERT_EQ(p.list().size(), 1u);
  EXPECT_EQ(p.list()[0].text(), "preset = : must not be empty");
  EXPECT_EQ(OptionProblems::text_of(0.25), "0.25");
  EXPECT_EQ(OptionProblems::text_of(int64_t{3000000}), "3000000");
  EXPECT_EQ(OptionProblems::text_of(true), "true");
}

}  // namespace
}  // namespace skystitch
