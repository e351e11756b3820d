// Unit conversions used across modules.
#pragma once

#include <numbers>

namespace skystitch {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr double kRadToDeg = 180.0 / std::numbers::pi;

}  // namespace skystitch
