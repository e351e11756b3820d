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

// The q-quantile (0..1) by the nearest rank; 0 for no values.
inline double quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  const double clamped = std::clamp(q, 0.0, 1.0);
  const auto k = static_cast<std::ptrdiff_t>(clamped * static_cast<double>(values.size() - 1) + 0.5);
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[static_cast<size_t>(k)];
}

}  // namespace skystitch
