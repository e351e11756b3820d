#include "skystitch/io/video.h"

#include <algorithm>
#include <chrono>
#include <deque>
#include <cmath>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <mutex>
#include <random>

#include <spdlog/spdlog.h>

namespace skystitch {
namespace {

// FFmpeg's own log goes to stderr at its default level (info), and a lossy live stream makes its
// decoder print a line per damaged slice: keep only fatal messages. What goes wrong reaches the
// user through our Status messages and counters (corrupt_packets(), damaged frames).
void quiet_ffmpeg_logging() {
  static std::once_flag once;
  std::call_once(once, [] { av_log_set_level(AV_LOG_FATAL); });
}

std::string av_error_text(int code) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(code, buf, sizeof(buf));
  return buf;
}

}  // namespace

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
    if (ret < 0) return Status::error(path + ": encoding failed: " + av_error_text(ret));
    for (;;) {
      ret = avcodec_receive_packet(codec, packet);
      if (ret == AVERROR(EAGAIN) || ret == AVERROR_EOF) return Status();
      if (ret < 0) return Status::error(path + ": encoding failed: " + av_error_text(ret));
      av_packet_rescale_ts(packet, codec->time_base, stream->time_base);
      packet->stream_index = stream->index;
      // Not interleaved: write() already hands packets over in order (a frame's KLV, then its
      // video), and the interleaver would hold each video packet back until the next frame's KLV.
      ret = klv != nullptr ? av_write_frame(format, packet) : av_interleaved_write_frame(format, packet);
      av_packet_unref(packet);
      if (ret < 0) return Status::error(path + ": write failed: " + av_error_text(ret));
    }
  }
};

VideoWriter::VideoWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
VideoWriter::~VideoWriter() {
  if (impl_ && !impl_->closed) {
    if (Status s = close(); !s) spdlog::error("{}", s.message());
  }
}

Result<std::unique_ptr<VideoWriter>> VideoWriter::open(const std::string& path, int width, int height,
                                                       const VideoWriterOptions& options) {
  quiet_ffmpeg_logging();
  if (Status s = options.check().status(path + ": video writer"); !s) return s;
  if (width <= 0 || height <= 0 || width % 2 || height % 2) {
    return Status::error(path + ": frame size " + std::to_string(width) + "x" + std::to_string(height) +
                         " must be positive and even for H.264 4:2:0");
  }
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->width = width;
  impl->height = height;
  std::string container = options.container;
  if (container.empty() && (path.rfind("udp://", 0) == 0 || (path.size() > 3 && path.substr(path.size() - 3) == ".ts")))
    container = "mpegts";
  if (path.find("://") != std::string::npos) avformat_network_init();
  // MPEG-TS over UDP: 7 transport packets (1316 bytes) per datagram, so no packet straddles two.
  std::string url = path;
  if (path.rfind("udp://", 0) == 0 && path.find("pkt_size") == std::string::npos)
    url += (path.find('?') == std::string::npos ? "?" : "&") + std::string("pkt_size=1316");
  int ret = avformat_alloc_output_context2(&impl->format, nullptr, container.empty() ? nullptr : container.c_str(),
                                           path.c_str());
  if (ret < 0 || !impl->format) {
    return Status::error(path + ": no container format for this file name: " + av_error_text(ret));
  }
  const AVCodec* encoder = avcodec_find_encoder_by_name("libx264");
  if (!encoder) encoder = avcodec_find_encoder(AV_CODEC_ID_H264);
  if (!encoder) return Status::error("no H.264 encoder in this FFmpeg build (install libavcodec with libx264)");
  impl->stream = avformat_new_stream(impl->format, nullptr);
  impl->codec = avcodec_alloc_context3(encoder);
  if (!impl->stream || !impl->codec) return Status::error(path + ": out of memory");
  AVCodecContext* c = impl->codec;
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
  if (impl->format->oformat->flags & AVFMT_GLOBALHEADER) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  if (std::string(encoder->name) == "libx264") {
    av_opt_set(c->priv_data, "preset", options.preset.c_str(), 0);
    av_opt_set(c->priv_data, "crf", std::to_string(options.crf).c_str(), 0);
    if (options.zero_latency) av_opt_set(c->priv_data, "tune", "zerolatency", 0);
  }
  if ((ret = avcodec_open2(c, encoder, nullptr)) < 0) {
    return Status::error(path + ": cannot open the H.264 encoder: " + av_error_text(ret));
  }
  if ((ret = avcodec_parameters_from_context(impl->stream->codecpar, c)) < 0) {
    return Status::error(path + ": " + av_error_text(ret));
  }
  impl->stream->time_base = c->time_base;
  impl->stream->avg_frame_rate = c->framerate;
  if (options.klv_stream) {
    impl->klv = avformat_new_stream(impl->format, nullptr);
    if (!impl->klv) return Status::error(path + ": out of memory");
    impl->klv->codecpar->codec_type = AVMEDIA_TYPE_DATA;
    impl->klv->codecpar->codec_id = AV_CODEC_ID_SMPTE_KLV;
    impl->klv->time_base = c->time_base;
  }
  const bool faults = options.drop_share > 0 || options.corrupt_share > 0;
  if (faults && std::string(impl->format->oformat->name) != "mpegts")
    return Status::error(path + ": fault injection needs MPEG-TS output (a .ts file or udp://)");
  if (!(impl->format->oformat->flags & AVFMT_NOFILE)) {
    AVIOContext** target = &impl->format->pb;
    if (faults) {
      impl->fault = std::make_unique<FaultSink>();
      impl->fault->rng.seed(options.fault_seed);
      impl->fault->drop = options.drop_share;
      impl->fault->corrupt = options.corrupt_share;
      target = &impl->fault->inner;
    }
    if ((ret = avio_open(target, url.c_str(), AVIO_FLAG_WRITE)) < 0) {
      return Status::error(path + ": cannot create file: " + av_error_text(ret));
    }
    if (faults) {
      constexpr int kBuffer = 188 * 64;
      auto* buffer = static_cast<unsigned char*>(av_malloc(kBuffer));
      impl->format->pb = buffer ? avio_alloc_context(buffer, kBuffer, 1, impl->fault.get(), nullptr, &FaultSink::write, nullptr)
                                : nullptr;
      if (!impl->format->pb) {
        av_free(buffer);
        return Status::error(path + ": out of memory");
      }
    }
  }
  // Bit-exact output: no encoder version string that would differ between builds' timestamps.
  impl->format->flags |= AVFMT_FLAG_BITEXACT;
  AVDictionary* muxer_options = nullptr;
  if (options.fragmented) {
    if (std::string(impl->format->oformat->name) != "mp4" && std::string(impl->format->oformat->name) != "mov")
      return Status::error(path + ": fragmented output needs an MP4 file");
    av_dict_set(&muxer_options, "movflags", "frag_keyframe+empty_moov+default_base_moof", 0);
  }
  // MPEG-TS: give video PES packets their length (when under 64 kB), so that a demultiplexer can
  // hand a frame on when it is complete instead of when the next one starts (a frame of latency).
  if (std::string(impl->format->oformat->name) == "mpegts") av_dict_set(&muxer_options, "omit_video_pes_length", "0", 0);
  ret = avformat_write_header(impl->format, &muxer_options);
  av_dict_free(&muxer_options);
  if (ret < 0) {
    return Status::error(path + ": cannot write the container header: " + av_error_text(ret));
  }
  impl->header_written = true;
  impl->frame = av_frame_alloc();
  impl->packet = av_packet_alloc();
  if (!impl->frame || !impl->packet) return Status::error(path + ": out of memory");
  impl->frame->format = c->pix_fmt;
  impl->frame->width = width;
  impl->frame->height = height;
  if ((ret = av_frame_get_buffer(impl->frame, 0)) < 0) return Status::error(path + ": " + av_error_text(ret));
  impl->sws = sws_getContext(width, height, AV_PIX_FMT_BGR24, width, height, AV_PIX_FMT_YUV420P,
                             SWS_BILINEAR | SWS_ACCURATE_RND, nullptr, nullptr, nullptr);
  if (!impl->sws) return Status::error(path + ": cannot set up colour conversion");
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
  if (ret < 0) return Status::error(m.path + ": " + av_error_text(ret));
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
    if (ret < 0) return Status::error(m.path + ": KLV write failed: " + av_error_text(ret));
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
  if (ret < 0) return Status::error(m.path + ": cannot finalise the file: " + av_error_text(ret));
  return Status();
}

int64_t VideoWriter::transport_packets() const { return impl_->fault ? impl_->fault->total : 0; }
int64_t VideoWriter::transport_packets_dropped() const { return impl_->fault ? impl_->fault->dropped : 0; }
int64_t VideoWriter::transport_packets_corrupted() const { return impl_->fault ? impl_->fault->corrupted : 0; }

// ---------------------------------------------------------------------------------------------------
struct VideoReader::Impl {
  std::string path;
  AVFormatContext* format = nullptr;
  AVCodecContext* codec = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* sws = nullptr;
  int sws_width = 0, sws_height = 0, sws_format = -1;
  int stream_index = -1;
  bool draining = false;
  bool finished = false;
  int64_t corrupt = 0;
  int64_t frames = 0;
  int64_t last_index = -1;
  bool damaged_until_key = false;  // an error was concealed since the last clean key frame
  int consecutive_errors = 0;
  int klv_index = -1;                                        // the KLV data stream, if any
  std::deque<std::pair<int64_t, std::vector<uint8_t>>> klv;  // (pts us, bytes) waiting for their frame
  VideoReaderOptions options;
  bool seen_key = false;
  int64_t video_packets = 0;          // handed to the decoder
  bool live = false;                  // a network stream, read without the H.264 parser
  AVPacket* pending = nullptr;        // live: a frame the demultiplexer split, being put back together
  bool assembling = false;
  bool timed_out = false;
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();

  // Blocking calls into FFmpeg poll this: give up when cancelled or past the deadline.
  static int interrupt(void* opaque) {
    auto* m = static_cast<Impl*>(opaque);
    if ((m->options.cancel != nullptr && m->options.cancel->load()) || std::chrono::steady_clock::now() > m->deadline) {
      m->timed_out = true;
      return 1;
    }
    return 0;
  }
  void send(AVPacket* p) {
    ++video_packets;
    const int r = avcodec_send_packet(codec, p);
    if (r < 0 && r != AVERROR(EAGAIN)) {
      if (corrupt++ == 0) spdlog::warn("{}: skipping corrupt video data: {}", path, av_error_text(r));
      damaged_until_key = true;
    }
  }
  void arm(double seconds) {
    timed_out = false;
    deadline = seconds > 0 ? std::chrono::steady_clock::now() + std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6))
                           : std::chrono::steady_clock::time_point::max();
  }

  ~Impl() {
    sws_freeContext(sws);
    av_packet_free(&pending);
    av_packet_free(&packet);
    av_frame_free(&frame);
    avcodec_free_context(&codec);
    avformat_close_input(&format);
  }
};

VideoReader::VideoReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
VideoReader::~VideoReader() = default;

Result<std::unique_ptr<VideoReader>> VideoReader::open(const std::string& path, const VideoReaderOptions& options) {
  quiet_ffmpeg_logging();
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->options = options;
  const bool live = path.find("://") != std::string::npos;  // a network stream
  if (live) avformat_network_init();
  impl->format = avformat_alloc_context();
  if (!impl->format) return Status::error(path + ": out of memory");
  impl->format->interrupt_callback = {&Impl::interrupt, impl.get()};
  impl->arm(options.open_timeout_s > 0 ? options.open_timeout_s : options.timeout_s);
  // A live network stream: probe briefly (a key frame and the stream table), not FFmpeg's default
  // 5 s, which would delay the first frame by as much and queue that much video.
  AVDictionary* format_options = nullptr;
  if (live) {
    av_dict_set(&format_options, "analyzeduration", "400000", 0);
    av_dict_set(&format_options, "probesize", "2000000", 0);
    av_dict_set(&format_options, "fpsprobesize", "0", 0);
  }
  int ret = avformat_open_input(&impl->format, path.c_str(), nullptr, &format_options);
  av_dict_free(&format_options);
  if (ret < 0) {
    return Status::error(path + (impl->timed_out ? ": no data within the timeout" : ": cannot open video: " + av_error_text(ret)));
  }
  // A live stream: no parser on the video. The sender puts one frame in each PES packet, and the
  // H.264 parser would hold every frame back until the next one starts (a frame of latency). Nor
  // a probe: the transport stream's program table already names the codecs, and the decoder takes
  // the picture size from the stream; probing would hold the first frames back.
  if (live) impl->format->flags |= AVFMT_FLAG_NOPARSE | AVFMT_FLAG_NOFILLIN;
  impl->live = live;
  bool has_video = false;
  for (unsigned k = 0; k < impl->format->nb_streams; ++k)
    has_video |= impl->format->streams[k]->codecpar->codec_type == AVMEDIA_TYPE_VIDEO &&
                 impl->format->streams[k]->codecpar->codec_id != AV_CODEC_ID_NONE;
  if (!live || !has_video) {
    if ((ret = avformat_find_stream_info(impl->format, nullptr)) < 0) {
      return Status::error(path + (impl->timed_out ? ": no stream information within the timeout"
                                                   : ": cannot read stream information: " + av_error_text(ret)));
    }
  }
  const AVCodec* decoder = nullptr;
  ret = av_find_best_stream(impl->format, AVMEDIA_TYPE_VIDEO, -1, -1, &decoder, 0);
  if (ret < 0 || !decoder) return Status::error(path + ": no decodable video stream");
  impl->stream_index = ret;
  for (unsigned k = 0; k < impl->format->nb_streams; ++k)
    if (impl->format->streams[k]->codecpar->codec_id == AV_CODEC_ID_SMPTE_KLV && impl->klv_index < 0)
      impl->klv_index = static_cast<int>(k);
  impl->codec = avcodec_alloc_context3(decoder);
  if (!impl->codec) return Status::error(path + ": out of memory");
  avcodec_parameters_to_context(impl->codec, impl->format->streams[ret]->codecpar);
  // Files: the decoder picks its threads. Live streams: one thread, since frame threads hold back
  // a frame each (latency) and a ground station decodes several streams side by side anyway.
  impl->codec->thread_count = live ? 1 : 0;
  if (live) impl->codec->flags |= AV_CODEC_FLAG_LOW_DELAY;  // no reorder wait
  if ((ret = avcodec_open2(impl->codec, decoder, nullptr)) < 0) {
    return Status::error(path + ": cannot open decoder: " + av_error_text(ret));
  }
  impl->frame = av_frame_alloc();
  impl->packet = av_packet_alloc();
  impl->pending = av_packet_alloc();
  if (!impl->frame || !impl->packet || !impl->pending) return Status::error(path + ": out of memory");
  return std::unique_ptr<VideoReader>(new VideoReader(std::move(impl)));
}

int VideoReader::width() const { return impl_->codec->width; }
int VideoReader::height() const { return impl_->codec->height; }
double VideoReader::fps() const {
  const AVRational r = impl_->format->streams[impl_->stream_index]->avg_frame_rate;
  return r.den ? av_q2d(r) : 0.0;
}
int64_t VideoReader::frame_count() const { return impl_->format->streams[impl_->stream_index]->nb_frames; }
int64_t VideoReader::corrupt_packets() const { return impl_->corrupt; }
int64_t VideoReader::frames_read() const { return impl_->frames; }

bool VideoReader::has_klv_stream() const { return impl_->klv_index >= 0; }
bool VideoReader::seen_key_frame() const { return impl_->seen_key; }
bool VideoReader::timed_out() const { return impl_->timed_out; }
int64_t VideoReader::video_packets() const { return impl_->video_packets; }

bool VideoReader::read(cv::Mat* bgr, int64_t* index, bool* damaged, std::vector<std::vector<uint8_t>>* klv) {
  Impl& m = *impl_;
  while (!m.finished) {
    int ret = avcodec_receive_frame(m.codec, m.frame);
    if (ret == 0) {
      const int w = m.frame->width, h = m.frame->height;
      if (!m.sws || w != m.sws_width || h != m.sws_height || m.frame->format != m.sws_format) {
        sws_freeContext(m.sws);
        m.sws = sws_getContext(w, h, static_cast<AVPixelFormat>(m.frame->format), w, h, AV_PIX_FMT_BGR24,
                               SWS_BILINEAR | SWS_ACCURATE_RND, nullptr, nullptr, nullptr);
        m.sws_width = w;
        m.sws_height = h;
        m.sws_format = m.frame->format;
        if (!m.sws) {
          spdlog::error("{}: cannot convert pixel format {}", m.path, m.frame->format);
          m.finished = true;
          return false;
        }
      }
      bgr->create(h, w, CV_8UC3);
      uint8_t* dst[1] = {bgr->data};
      const int dst_stride[1] = {static_cast<int>(bgr->step[0])};
      sws_scale(m.sws, m.frame->data, m.frame->linesize, 0, h, dst, dst_stride);
      if (index != nullptr) {
        const AVStream* st = m.format->streams[m.stream_index];
        const int64_t ts = m.frame->best_effort_timestamp;
        const AVRational rate = st->avg_frame_rate.num > 0 ? st->avg_frame_rate : st->r_frame_rate;
        if (ts != AV_NOPTS_VALUE && rate.num > 0 && st->time_base.den > 0) {
          const int64_t start = st->start_time != AV_NOPTS_VALUE ? st->start_time : 0;
          *index = static_cast<int64_t>(std::llround(static_cast<double>(ts - start) * av_q2d(st->time_base) * av_q2d(rate)));
          *index = std::max(*index, m.last_index + 1);  // never backwards
        } else {
          *index = m.last_index + 1;
        }
        m.last_index = *index;
      }
      if (klv != nullptr) {
        klv->clear();
        const int64_t ts = m.frame->best_effort_timestamp;
        if (ts != AV_NOPTS_VALUE) {
          const int64_t us = av_rescale_q(ts, m.format->streams[m.stream_index]->time_base, AVRational{1, 1000000});
          // This frame's units go out; older ones (their frame is gone) and ones stamped far ahead (a
          // damaged PES header) are dropped; the rest wait for their frames.
          std::deque<std::pair<int64_t, std::vector<uint8_t>>> later;
          for (auto& [pts, bytes] : m.klv) {
            if (std::llabs(pts - us) <= 1000) {
              klv->push_back(std::move(bytes));
            } else if (pts > us && pts < us + 10'000'000) {
              later.emplace_back(pts, std::move(bytes));
            }
          }
          m.klv = std::move(later);
        }
      }
      if (m.frame->key_frame && m.frame->decode_error_flags == 0) m.damaged_until_key = false;
      if (m.frame->key_frame) m.seen_key = true;  // a picture from here on, concealed or not
      if (m.frame->decode_error_flags != 0 || (m.frame->flags & AV_FRAME_FLAG_CORRUPT)) m.damaged_until_key = true;
      if (damaged != nullptr) *damaged = m.damaged_until_key;
      av_frame_unref(m.frame);
      ++m.frames;
      return true;
    }
    if (ret == AVERROR_EOF) {
      m.finished = true;
      return false;
    }
    if (ret != AVERROR(EAGAIN)) {
      // A decoding error on the frame: count it and keep going, unless the decoder is stuck.
      ++m.corrupt;
      m.damaged_until_key = true;
      if (++m.consecutive_errors > 1000) {
        spdlog::error("{}: decoder keeps failing, giving up: {}", m.path, av_error_text(ret));
        m.finished = true;
        return false;
      }
      continue;
    }
    m.consecutive_errors = 0;
    if (m.draining) {
      m.finished = true;
      return false;
    }
    // The decoder needs input.
    m.arm(m.options.timeout_s);
    ret = av_read_frame(m.format, m.packet);
    if (ret < 0) {
      if (m.timed_out || ret == AVERROR_EXIT) {
        m.timed_out = true;
        m.finished = true;  // no data within the timeout (or cancelled): the caller reopens or stops
        return false;
      }
      if (ret != AVERROR_EOF) spdlog::warn("{}: read error, treating as end of stream: {}", m.path, av_error_text(ret));
      m.draining = true;
      if (m.assembling) {
        m.send(m.pending);
        m.assembling = false;
      }
      avcodec_send_packet(m.codec, nullptr);
      continue;
    }
    if (m.packet->stream_index == m.klv_index && m.packet->pts != AV_NOPTS_VALUE) {
      const int64_t us = av_rescale_q(m.packet->pts, m.format->streams[m.klv_index]->time_base, AVRational{1, 1000000});
      m.klv.emplace_back(us, std::vector<uint8_t>(m.packet->data, m.packet->data + m.packet->size));
      while (m.klv.size() > std::max<size_t>(1, m.options.max_klv_units)) m.klv.pop_front();
    }
    if (m.packet->stream_index == m.stream_index) {
      if (!m.live) {
        m.send(m.packet);
      } else {
        // Unparsed PES packets are whole frames, except that the demultiplexer hands a PES of more
        // than 200 kB (an HD key frame) on in a full buffer and continuation packets without
        // timestamps: put those back together before decoding.
        constexpr int kSplit = 200 * 1024 - 188;
        const bool continuation = m.assembling && m.packet->pts == AV_NOPTS_VALUE;
        if (continuation) {
          const int old_size = m.pending->size;
          if (av_grow_packet(m.pending, m.packet->size) == 0) {
            std::copy(m.packet->data, m.packet->data + m.packet->size, m.pending->data + old_size);
          }
          if (m.packet->size <= kSplit) {
            m.send(m.pending);
            av_packet_unref(m.pending);
            m.assembling = false;
          }
        } else {
          if (m.assembling) {
            m.send(m.pending);
            av_packet_unref(m.pending);
            m.assembling = false;
          }
          if (m.packet->size > kSplit && av_packet_ref(m.pending, m.packet) == 0 && av_packet_make_writable(m.pending) == 0) {
            m.assembling = true;
          } else {
            m.send(m.packet);
          }
        }
      }
    }
    av_packet_unref(m.packet);
  }
  return false;
}

}  // namespace skystitch
