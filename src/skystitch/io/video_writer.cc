#include "skystitch/io/video.h"

#include <algorithm>
#include <random>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <spdlog/spdlog.h>

#include "skystitch/io/ffmpeg_common.h"

namespace skystitch {

OptionProblems VideoWriterOptions::check() const {
  return OptionProblems()
      .in_range("fps", fps, 1, 1000)
      .in_range("crf", crf, 0, 51)
      .at_least("gop", gop, 1)
      .at_least("threads", threads, 0)
      .require(!preset.empty(), "preset", preset, "must name an x264 preset")
      .at_least("drop_share", drop_share, 0.0)
      .at_least("corrupt_share", corrupt_share, 0.0)
      .at_most("drop_share + corrupt_share", drop_share + corrupt_share, 1.0);
}

// ---------------------------------------------------------------------------------------------------
// A lossy link for tests: sits between the muxer and the real output, and drops or damages whole
// 188-byte transport packets at the configured rates.
struct FaultSink {
  AVIOContext* inner = nullptr;
  std::vector<uint8_t> partial;
  std::mt19937_64 rng;
  double drop = 0.0, corrupt = 0.0;
  int64_t total = 0, dropped = 0, corrupted = 0;

  static int write(void* opaque, uint8_t* buf, int size) {  // FFmpeg 5 signature (not const)
    auto* f = static_cast<FaultSink*>(opaque);
    f->partial.insert(f->partial.end(), buf, buf + size);
    constexpr size_t kTs = 188;
    size_t used = 0;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    while (f->partial.size() - used >= kTs) {
      uint8_t* p = f->partial.data() + used;
      used += kTs;
      ++f->total;
      const double r = u(f->rng);
      if (r < f->drop) {
        ++f->dropped;
        continue;
      }
      if (r < f->drop + f->corrupt) {
        ++f->corrupted;
        for (int k = 0; k < 8; ++k) p[4 + f->rng() % (kTs - 4)] = static_cast<uint8_t>(f->rng());
      }
      avio_write(f->inner, p, kTs);
    }
    f->partial.erase(f->partial.begin(), f->partial.begin() + static_cast<std::ptrdiff_t>(used));
    return size;
  }
};

struct VideoWriter::Impl {
  std::unique_ptr<FaultSink> fault;
  std::string path;
  AVFormatContext* format = nullptr;
  AVCodecContext* codec = nullptr;
  AVStream* stream = nullptr;
  AVStream* klv = nullptr;  // the KLV data stream, when asked for
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* sws = nullptr;
  int width = 0, height = 0;
  bool header_written = false;
  bool closed = false;

  Status open_container(const VideoWriterOptions& options);
  Status open_encoder(const VideoWriterOptions& options);
  Status open_output(const VideoWriterOptions& options);
  Status write_header(const VideoWriterOptions& options);
  Status allocate_frame();

  ~Impl() {
    sws_freeContext(sws);
    av_packet_free(&packet);
    av_frame_free(&frame);
    avcodec_free_context(&codec);
    if (format) {
      if (fault) {
        if (format->pb) {
          av_freep(&format->pb->buffer);
          avio_context_free(&format->pb);
        }
        if (fault->inner) avio_closep(&fault->inner);
      } else if (!(format->oformat->flags & AVFMT_NOFILE) && format->pb) {
        avio_closep(&format->pb);
      }
      avformat_free_context(format);
    }
  }

  // Sends `f` (nullptr flushes) and writes every packet the encoder returns.
  Status encode(AVFrame* f) {
    int ret = avcodec_send_frame(codec, f);
    if (ret < 0) return Status::error(path + ": encoding failed: " + ffmpeg::error_text(ret));
    for (;;) {
      ret = avcodec_receive_packet(codec, packet);
      if (ret == AVERROR(EAGAIN) || ret == AVERROR_EOF) return Status();
      if (ret < 0) return Status::error(path + ": encoding failed: " + ffmpeg::error_text(ret));
      av_packet_rescale_ts(packet, codec->time_base, stream->time_base);
      packet->stream_index = stream->index;
      // Not interleaved: write() already hands packets over in order (a frame's KLV, then its
      // video), and the interleaver would hold each video packet back until the next frame's KLV.
      ret = klv != nullptr ? av_write_frame(format, packet) : av_interleaved_write_frame(format, packet);
      av_packet_unref(packet);
      if (ret < 0) return Status::error(path + ": write failed: " + ffmpeg::error_text(ret));
    }
  }
};

VideoWriter::VideoWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
VideoWriter::~VideoWriter() {
  if (impl_ && !impl_->closed) {
    if (Status s = close(); !s) spdlog::error("{}", s.message());
  }
}

// The container for the path's kind: MPEG-TS for udp:// and .ts, else by the file name.
Status VideoWriter::Impl::open_container(const VideoWriterOptions& options) {
  std::string container = options.container;
  if (container.empty() && (path.rfind("udp://", 0) == 0 || (path.size() > 3 && path.substr(path.size() - 3) == ".ts")))
    container = "mpegts";
  if (path.find("://") != std::string::npos) avformat_network_init();
  const int ret = avformat_alloc_output_context2(&format, nullptr, container.empty() ? nullptr : container.c_str(),
                                                 path.c_str());
  if (ret < 0 || !format) return Status::error(path + ": no container format for this file name: " + ffmpeg::error_text(ret));
  return Status();
}

// x264 (or FFmpeg's H.264 encoder), one frame in and one out, and the KLV stream when asked for.
Status VideoWriter::Impl::open_encoder(const VideoWriterOptions& options) {
  const AVCodec* encoder = avcodec_find_encoder_by_name("libx264");
  if (!encoder) encoder = avcodec_find_encoder(AV_CODEC_ID_H264);
  if (!encoder) return Status::error("no H.264 encoder in this FFmpeg build (install libavcodec with libx264)");
  stream = avformat_new_stream(format, nullptr);
  codec = avcodec_alloc_context3(encoder);
  if (!stream || !codec) return Status::error(path + ": out of memory");
  AVCodecContext* c = codec;
  c->width = width;
  c->height = height;
  c->time_base = AVRational{1, options.fps};
  c->framerate = AVRational{options.fps, 1};
  c->pix_fmt = AV_PIX_FMT_YUV420P;
  c->gop_size = options.gop;
  c->max_b_frames = 0;  // one frame in, one frame out: what a live link needs
  c->thread_count = options.threads;
  c->color_range = AVCOL_RANGE_MPEG;
  c->colorspace = AVCOL_SPC_SMPTE170M;
  c->color_primaries = AVCOL_PRI_SMPTE170M;
  c->color_trc = AVCOL_TRC_SMPTE170M;
  if (format->oformat->flags & AVFMT_GLOBALHEADER) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  if (std::string(encoder->name) == "libx264") {
    av_opt_set(c->priv_data, "preset", options.preset.c_str(), 0);
    av_opt_set(c->priv_data, "crf", std::to_string(options.crf).c_str(), 0);
    if (options.zero_latency) av_opt_set(c->priv_data, "tune", "zerolatency", 0);
  }
  int ret = avcodec_open2(c, encoder, nullptr);
  if (ret < 0) return Status::error(path + ": cannot open the H.264 encoder: " + ffmpeg::error_text(ret));
  if ((ret = avcodec_parameters_from_context(stream->codecpar, c)) < 0)
    return Status::error(path + ": " + ffmpeg::error_text(ret));
  stream->time_base = c->time_base;
  stream->avg_frame_rate = c->framerate;
  if (options.klv_stream) {
    klv = avformat_new_stream(format, nullptr);
    if (!klv) return Status::error(path + ": out of memory");
    klv->codecpar->codec_type = AVMEDIA_TYPE_DATA;
    klv->codecpar->codec_id = AV_CODEC_ID_SMPTE_KLV;
    klv->time_base = c->time_base;
  }
  return Status();
}

// The file or network output, behind the fault injector when one is asked for.
Status VideoWriter::Impl::open_output(const VideoWriterOptions& options) {
  const bool faults = options.drop_share > 0 || options.corrupt_share > 0;
  if (faults && std::string(format->oformat->name) != "mpegts")
    return Status::error(path + ": fault injection needs MPEG-TS output (a .ts file or udp://)");
  if (format->oformat->flags & AVFMT_NOFILE) return Status();
  // MPEG-TS over UDP: 7 transport packets (1316 bytes) per datagram, so no packet straddles two.
  std::string url = path;
  if (path.rfind("udp://", 0) == 0 && path.find("pkt_size") == std::string::npos)
    url += (path.find('?') == std::string::npos ? "?" : "&") + std::string("pkt_size=1316");
  AVIOContext** target = &format->pb;
  if (faults) {
    fault = std::make_unique<FaultSink>();
    fault->rng.seed(options.fault_seed);
    fault->drop = options.drop_share;
    fault->corrupt = options.corrupt_share;
    target = &fault->inner;
  }
  const int ret = avio_open(target, url.c_str(), AVIO_FLAG_WRITE);
  if (ret < 0) return Status::error(path + ": cannot create file: " + ffmpeg::error_text(ret));
  if (!faults) return Status();
  constexpr int kBuffer = 188 * 64;
  auto* buffer = static_cast<unsigned char*>(av_malloc(kBuffer));
  format->pb = buffer ? avio_alloc_context(buffer, kBuffer, 1, fault.get(), nullptr, &FaultSink::write, nullptr) : nullptr;
  if (!format->pb) {
    av_free(buffer);
    return Status::error(path + ": out of memory");
  }
  return Status();
}

Status VideoWriter::Impl::write_header(const VideoWriterOptions& options) {
  // Bit-exact output: no encoder version string that would differ between builds' timestamps.
  format->flags |= AVFMT_FLAG_BITEXACT;
  AVDictionary* muxer_options = nullptr;
  if (options.fragmented) {
    if (std::string(format->oformat->name) != "mp4" && std::string(format->oformat->name) != "mov")
      return Status::error(path + ": fragmented output needs an MP4 file");
    av_dict_set(&muxer_options, "movflags", "frag_keyframe+empty_moov+default_base_moof", 0);
  }
  // MPEG-TS: give video PES packets their length (when under 64 kB), so that a demultiplexer can
  // hand a frame on when it is complete instead of when the next one starts (a frame of latency).
  if (std::string(format->oformat->name) == "mpegts") av_dict_set(&muxer_options, "omit_video_pes_length", "0", 0);
  const int ret = avformat_write_header(format, &muxer_options);
  av_dict_free(&muxer_options);
  if (ret < 0) return Status::error(path + ": cannot write the container header: " + ffmpeg::error_text(ret));
  header_written = true;
  return Status();
}

// The YUV frame the BGR input is converted into.
Status VideoWriter::Impl::allocate_frame() {
  frame = av_frame_alloc();
  packet = av_packet_alloc();
  if (!frame || !packet) return Status::error(path + ": out of memory");
  frame->format = codec->pix_fmt;
  frame->width = width;
  frame->height = height;
  if (const int ret = av_frame_get_buffer(frame, 0); ret < 0) return Status::error(path + ": " + ffmpeg::error_text(ret));
  sws = sws_getContext(width, height, AV_PIX_FMT_BGR24, width, height, AV_PIX_FMT_YUV420P,
                       SWS_BILINEAR | SWS_ACCURATE_RND, nullptr, nullptr, nullptr);
  if (!sws) return Status::error(path + ": cannot set up colour conversion");
  return Status();
}

Result<std::unique_ptr<VideoWriter>> VideoWriter::open(const std::string& path, int width, int height,
                                                       const VideoWriterOptions& options) {
  ffmpeg::quiet_logging();
  if (Status s = options.check().status(path + ": video writer"); !s) return s;
  if (width <= 0 || height <= 0 || width % 2 || height % 2) {
    return Status::error(path + ": frame size " + std::to_string(width) + "x" + std::to_string(height) +
                         " must be positive and even for H.264 4:2:0");
  }
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->width = width;
  impl->height = height;
  for (auto step : {&Impl::open_container, &Impl::open_encoder, &Impl::open_output, &Impl::write_header})
    if (Status s = ((*impl).*step)(options); !s) return s;
  if (Status s = impl->allocate_frame(); !s) return s;
  return std::unique_ptr<VideoWriter>(new VideoWriter(std::move(impl)));
}

Status VideoWriter::write(const cv::Mat& bgr, std::span<const uint8_t> klv) {
  if (klv.empty()) return write(bgr, std::span<const std::vector<uint8_t>>());
  const std::vector<uint8_t> unit(klv.begin(), klv.end());
  return write(bgr, std::span<const std::vector<uint8_t>>(&unit, 1));
}

Status VideoWriter::write(const cv::Mat& bgr, std::span<const std::vector<uint8_t>> klv_units) {
  Impl& m = *impl_;
  if (m.closed) return Status::error(m.path + ": write after close");
  if (bgr.type() != CV_8UC3 || bgr.cols != m.width || bgr.rows != m.height) {
    return Status::error(m.path + ": frame must be " + std::to_string(m.width) + "x" + std::to_string(m.height) +
                         " 8-bit BGR");
  }
  int ret = av_frame_make_writable(m.frame);
  if (ret < 0) return Status::error(m.path + ": " + ffmpeg::error_text(ret));
  const uint8_t* src[1] = {bgr.data};
  const int src_stride[1] = {static_cast<int>(bgr.step[0])};
  sws_scale(m.sws, src, src_stride, 0, m.height, m.frame->data, m.frame->linesize);
  m.frame->pts = frames_;
  for (const std::vector<uint8_t>& klv : klv_units) {
    if (m.klv == nullptr || klv.empty()) continue;
    // The frame's metadata first, stamped with the frame's presentation time.
    AVPacket* p = av_packet_alloc();
    if (p == nullptr || av_new_packet(p, static_cast<int>(klv.size())) < 0) {
      av_packet_free(&p);
      return Status::error(m.path + ": out of memory");
    }
    std::copy(klv.begin(), klv.end(), p->data);
    p->pts = p->dts = av_rescale_q(frames_, m.codec->time_base, m.klv->time_base);
    p->stream_index = m.klv->index;
    p->flags |= AV_PKT_FLAG_KEY;
    ret = av_write_frame(m.format, p);
    av_packet_free(&p);
    if (ret < 0) return Status::error(m.path + ": KLV write failed: " + ffmpeg::error_text(ret));
  }
  if (Status s = m.encode(m.frame); !s) return s;
  ++frames_;
  if (m.klv != nullptr && m.format->pb != nullptr) {
    // A live link: the frame's last datagram goes now, not when the next frame fills it.
    avio_flush(m.format->pb);
    if (m.fault) avio_flush(m.fault->inner);
  }
  return Status();
}

Status VideoWriter::close() {
  Impl& m = *impl_;
  if (m.closed) return Status();
  m.closed = true;
  Status flushed = m.encode(nullptr);
  const int ret = av_write_trailer(m.format);
  if (m.fault) {
    avio_flush(m.format->pb);
    avio_flush(m.fault->inner);
  }
  if (!flushed) return flushed;
  if (ret < 0) return Status::error(m.path + ": cannot finalise the file: " + ffmpeg::error_text(ret));
  return Status();
}

int64_t VideoWriter::transport_packets() const { return impl_->fault ? impl_->fault->total : 0; }
int64_t VideoWriter::transport_packets_dropped() const { return impl_->fault ? impl_->fault->dropped : 0; }
int64_t VideoWriter::transport_packets_corrupted() const { return impl_->fault ? impl_->fault->corrupted : 0; }

}  // namespace skystitch
