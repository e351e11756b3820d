#include "skystitch/io/data_stream.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
}

namespace skystitch {

Result<DataStreamInfo> read_data_stream(const std::string& path) {
  AVFormatContext* format = nullptr;
  if (avformat_open_input(&format, path.c_str(), nullptr, nullptr) < 0)
    return Status::error(path + ": cannot open (missing, unreadable or not a media container)");
  struct Closer {
    AVFormatContext** f;
    ~Closer() { avformat_close_input(f); }
  } closer{&format};
  if (avformat_find_stream_info(format, nullptr) < 0) return Status::error(path + ": cannot read its streams");
  DataStreamInfo info;
  int data_index = -1;
  for (unsigned k = 0; k < format->nb_streams; ++k) {
    const AVCodecParameters* p = format->streams[k]->codecpar;
    if (p->codec_type == AVMEDIA_TYPE_VIDEO) ++info.video_streams;
    if (p->codec_type == AVMEDIA_TYPE_DATA) {
      ++info.data_streams;
      if (data_index < 0) {
        data_index = static_cast<int>(k);
        info.data_codec = avcodec_get_name(p->codec_id);
      }
    }
  }
  if (data_index < 0) return Status::error(path + ": has no data stream");
  AVPacket* packet = av_packet_alloc();
  if (packet == nullptr) return Status::error(path + ": out of memory");
  const AVRational tb = format->streams[data_index]->time_base;
  while (av_read_frame(format, packet) >= 0) {
    if (packet->stream_index == data_index) {
      DataPacket d;
      if (packet->pts != AV_NOPTS_VALUE) d.pts_us = av_rescale_q(packet->pts, tb, AVRational{1, 1000000});
      d.bytes.assign(packet->data, packet->data + packet->size);
      info.packets.push_back(std::move(d));
    }
    av_packet_unref(packet);
  }
  av_packet_free(&packet);
  return info;
}

}  // namespace skystitch
