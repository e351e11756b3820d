// H.264 video files through FFmpeg's libraries: an encoder that writes BGR frames to MP4 (or any
// container FFmpeg knows by extension) and a decoder that reads any video FFmpeg opens into BGR frames.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct VideoWriterOptions {
  int fps = 20;                      // frames per second written into the container
  int crf = 18;                      // x264 constant rate factor: 0 lossless .. 51 worst; 18 is near transparent
  std::string preset = "veryfast";   // x264 speed/size trade-off
  int gop = 20;                      // frames between key frames
  int threads = 1;                   // encoder threads; 1 keeps output bit-exact across machines
  std::string container;             // FFmpeg muxer name ("mpegts", "mp4"); empty: from the file name
                                     //   (a udp:// or .ts target: MPEG-TS)
  bool klv_stream = false;           // also a KLV data stream (SMPTE 336M), filled by write(frame, klv)
  // Fault injection (MPEG-TS only): this share of the 188-byte transport packets is dropped, and
  // this share has bytes overwritten, drawn from fault_seed: a lossy link, reproducibly.
  double drop_share = 0.0;
  double corrupt_share = 0.0;
  uint64_t fault_seed = 1;
  // MP4 only: write fragments (a moof per key frame after an empty moov), so the file stays playable
  // up to its last fragment even when the process is killed before close().
  bool fragmented = false;
  // A live link: x264's zerolatency tuning (no look-ahead, no frame delay), so each frame leaves
  // the encoder as it is written instead of ~10 frames later.
  bool zero_latency = false;

  OptionProblems check() const;
};

class VideoWriter {
 public:
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  // Opens `path` for frames of width x height (both even, as 4:2:0 needs).
  static Result<std::unique_ptr<VideoWriter>> open(const std::string& path, int width, int height,
                                                   const VideoWriterOptions& options);
  // Encodes one CV_8UC3 BGR frame of the opened size; with a KLV stream, `klv` (whole KLV packets,
  // may be empty) is written to it with the frame's presentation time.
  Status write(const cv::Mat& bgr, std::span<const uint8_t> klv = {});
  // The same with several KLV units, each its own data packet (its own PES packet in MPEG-TS, so
  // a lost transport packet damages one unit only).
  Status write(const cv::Mat& bgr, std::span<const std::vector<uint8_t>> klv_units);
  // Flushes the encoder and finalises the file; write() after close() fails. Also done on destruction.
  Status close();
  int64_t frames_written() const { return frames_; }
  // Fault injection counts: transport packets written in all, dropped, corrupted.
  int64_t transport_packets() const;
  int64_t transport_packets_dropped() const;
  int64_t transport_packets_corrupted() const;

 private:
  struct Impl;
  explicit VideoWriter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  int64_t frames_ = 0;
};

struct VideoReaderOptions {
  // Network streams: a blocking open or read gives up after this long without data (0: never), so
  // a sender that stops is noticed instead of hanging the reader.
  double timeout_s = 0.0;
  double open_timeout_s = 0.0;                // the same for opening and probing the stream (0: timeout_s)
  bool open_waits = false;                    // opening waits for the stream's data until cancelled (a
                                              //   receiver listening for its sender): no open timeout
  const std::atomic<bool>* cancel = nullptr;  // set: pending opens and reads return at once
  size_t max_klv_units = 4096;                // KLV units waiting for their frame (the oldest go first)
  OptionProblems check() const {
    return OptionProblems()
        .at_least("timeout_s", timeout_s, 0.0)
        .at_least("open_timeout_s", open_timeout_s, 0.0)
        .at_least("max_klv_units", max_klv_units, size_t{1});
  }
};

class VideoReader {
 public:
  ~VideoReader();
  VideoReader(const VideoReader&) = delete;
  VideoReader& operator=(const VideoReader&) = delete;

  static Result<std::unique_ptr<VideoReader>> open(const std::string& path, const VideoReaderOptions& options = {});
  int width() const;
  int height() const;
  double fps() const;            // from the container; 0 when unknown
  int64_t frame_count() const;   // from the container; 0 when unknown

  // Decodes the next frame into a CV_8UC3 BGR image. Returns false at the end of the stream.
  // Corrupt packets are skipped and counted (corrupt_packets()), never fatal.
  // `index`, when given, receives the frame's index in the stream from its timestamp (frame 0 first),
  // so that a frame lost to corruption does not shift the frames after it; without timestamps it
  // is the count of frames returned before this one.
  // `damaged`, when given, is set for a frame the decoder had to conceal errors in, or that predicts
  // from such a frame (until the next key frame): its pixels may be displaced.
  // `klv`, when given, receives the KLV data stream's packets with the frame's presentation time,
  // one entry per data packet (empty when there is none); packets waiting for their frame are
  // bounded (VideoReaderOptions::max_klv_units).
  bool read(cv::Mat* bgr, int64_t* index = nullptr, bool* damaged = nullptr,
            std::vector<std::vector<uint8_t>>* klv = nullptr);
  bool has_klv_stream() const;
  // A key frame has been decoded (clean or with concealed errors): frames before it (a stream
  // joined mid-GOP) are not pictures.
  bool seen_key_frame() const;
  // read() returned false because of the timeout or the cancel flag rather than the end of the stream.
  bool timed_out() const;
  int64_t corrupt_packets() const;
  // Video packets handed to the decoder: with one frame per packet, those beyond frames_read() were
  // frames the decoder could not make a picture of (a stream joined before its first key frame).
  int64_t video_packets() const;
  int64_t frames_read() const;

 private:
  struct Impl;
  explicit VideoReader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace skystitch
