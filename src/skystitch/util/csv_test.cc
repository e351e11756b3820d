#include "skystitch/util/csv.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "skystitch/util/testing.h"

namespace skystitch {
namespace {

TEST(Csv, ParsesWholeFieldsOnly) {
  double d = 0;
  int64_t i = 0;
  EXPECT_TRUE(parse_double(" 2.5\r", &d));
  EXPECT_DOUBLE_EQ(d, 2.5);
  EXPECT_TRUE(parse_double("nan", &d));
  EXPECT_TRUE(std::isnan(d));
  EXPECT_TRUE(parse_double("-1e-3", &d));
  EXPECT_DOUBLE_EQ(d, -1e-3);
  EXPECT_FALSE(parse_double("1.0x", &d));
  EXPECT_FALSE(parse_double("", &d));
  EXPECT_FALSE(parse_double("1e999", &d));
  EXPECT_TRUE(parse_int64("1767225600000000", &i));
  EXPECT_EQ(i, 1767225600000000LL);
  EXPECT_FALSE(parse_int64("12.5", &i));
  EXPECT_EQ(split_csv_line("a,,b,").size(), 4u);
  EXPECT_EQ(split_csv_line("a,,b,")[1], "");
}

TEST(Csv, WriterWritesHeaderAndLinesAndReportsFailure) {
  skystitch::testing::TempDir dir("csv");
  {
    auto csv = CsvWriter::open(dir.file("x.csv"), "a,b");
    ASSERT_TRUE(csv.ok());
    (*csv)->line("%d,%.2f", 3, 0.5);
    EXPECT_TRUE((*csv)->close().ok());
  }
  std::ifstream in(dir.file("x.csv"));
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(), "a,b\n3,0.50\n");
  auto bad = CsvWriter::open(dir.file("no/such/dir/x.csv"), "a");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("x.csv"), std::string::npos);
}

}  // namespace
}  // namespace skystitch
