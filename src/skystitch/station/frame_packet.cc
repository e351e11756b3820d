#include "skystitch/station/frame_packet.h"

#include <stdexcept>

namespace skystitch {

FrameSet make_frame_set(int64_t t_us, int64_t index, std::vector<const FramePacket*> current,
                        const std::vector<const FramePacket*>& last) {
  if (!last.empty() && last.size() != current.size())
    throw std::invalid_argument("make_frame_set: one last packet per source, or none");
  FrameSet set;
  set.t_us = t_us;
  set.index = index;
  set.held.assign(current.size(), nullptr);
  for (size_t s = 0; s < last.size(); ++s)
    if (current[s] == nullptr) set.held[s] = last[s];
  set.packets = std::move(current);
  return set;
}

}  // namespace skystitch
