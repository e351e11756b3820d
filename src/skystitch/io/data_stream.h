// The packets of a container's first data stream (for example the KLV stream of an MPEG-TS file),
// as FFmpeg demultiplexes them, with their presentation times.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skystitch/util/status.h"

namespace skystitch {

struct DataPacket {
  int64_t pts_us = -1;  // presentation time, us (-1: none)
  std::vector<uint8_t> bytes;
};

struct DataStreamInfo {
  int video_streams = 0;
  int data_streams = 0;
  std::string data_codec;  // FFmpeg's name of the first data stream's codec ("klv" for KLV)
  std::vector<DataPacket> packets;
};

// Errors name the file: unreadable, not a container, or no data stream.
Result<DataStreamInfo> read_data_stream(const std::string& path);

}  // namespace skystitch
