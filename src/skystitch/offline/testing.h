// Helpers shared by the offline driver's tests (not installed).
#pragma once

#include "skystitch/offline/stitch_driver.h"
#include "skystitch/sim/testing.h"
#include "skystitch/station/testing.h"

namespace skystitch::testing {

inline StitchRunOptions quiet_run() {
  StitchRunOptions o;
  o.progress = false;
  return o;
}

}  // namespace skystitch::testing
