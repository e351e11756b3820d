// Small statistics shared by the stages' reports and summaries.
#pragma once

#include <algorithm>
#include <vector>

namespace skystitch {

// The median (the upper one of an even count); 0 for no values.
inline double median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), mid, values.end());
  return *mid;
}

}  // namespace skystitch
