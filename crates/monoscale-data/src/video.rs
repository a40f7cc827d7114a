//! Video input: H.264 (without B-frames) in an MP4/MOV/M4V container, or a raw Annex B
//! `.h264` stream, decoded with OpenH264 (built from its bundled source, no system library)
//! into a folder of frames that the folder reader opens like any other (`--features video`;
//! without it a video is a clear error that says how to get its frames).

use std::path::Path;

/// File extensions read as video (lower case).
pub const VIDEO_EXTENSIONS: [&str; 8] = ["mp4", "m4v", "mov", "h264", "264", "mkv", "avi", "webm"];

/// Whether `path` names a video file by its extension.
pub fn is_video(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

#[cfg(feature = "video")]
pub use decode::{VideoFrames, extract_video_frames};

#[cfg(feature = "video")]
mod decode {
    use std::io::BufReader;
    use std::path::{Path, PathBuf};

    use image::RgbImage;
    use monoscale_geom::Intrinsics;
    use openh264::decoder::{DecodedYUV, Decoder};
    use openh264::formats::YUVSource;
    use openh264::nal_units;

    use crate::DataError;
    use crate::folder::{CAMERA_TOML, CameraToml};
    use crate::resize::{Resolution, resize_rgb8, resized_intrinsics};

    /// What [`extract_video_frames`] wrote.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct VideoFrames {
        /// Frames written (`000000.png` on).
        pub frames: usize,
        /// The video's size, `(width, height)`.
        pub native_size: (u32, u32),
        /// The frame rate used for timestamps: the container's, else the camera file's.
        pub frame_rate_hz: f64,
    }

    fn video_err(path: &Path, message: impl Into<String>) -> DataError {
        DataError::Video {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// Decodes every frame of `video`, resizes it to `resolution` and writes it into
    /// `out_dir` as `NNNNNN.png`, with a `camera.toml` whose intrinsics are `camera`'s (read
    /// from `camera_path`, given at the video's own size) rescaled to `resolution`, so that
    /// the folder reader opens the result as a sequence. The frame rate is the container's
    /// when it has one.
    pub fn extract_video_frames(
        video: &Path,
        (camera, camera_path): (&CameraToml, &Path),
        resolution: Resolution,
        out_dir: &Path,
    ) -> Result<VideoFrames, DataError> {
        let extension = video
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or_default()
            .to_ascii_lowercase();
        let mut decoder =
            Decoder::new().map_err(|e| video_err(video, format!("starting the decoder: {e}")))?;
        let mut writer = FrameWriter {
            out_dir: out_dir.to_path_buf(),
            resolution,
            written: 0,
            native_size: None,
            video: video.to_path_buf(),
        };
        let container_rate = match extension.as_str() {
            "mp4" | "m4v" | "mov" => decode_mp4(video, &mut decoder, &mut writer)?,
            "h264" | "264" => {
                let bytes =
                    std::fs::read(video).map_err(|e| DataError::io(video.to_path_buf(), e))?;
                for packet in nal_units(&bytes) {
                    decode_packet(&mut decoder, packet, &mut writer)?;
                }
                None
            }
            other => {
                return Err(video_err(
                    video,
                    format!(
                        "the .{other} container is not read: give H.264 in MP4/MOV or a raw \
                         .h264 stream (e.g. `ffmpeg -i IN -c:v libx264 -profile:v baseline \
                         out.mp4`), or a folder of its frames"
                    ),
                ));
            }
        };
        let remaining = decoder
            .flush_remaining()
            .map_err(|e| video_err(video, format!("flushing the decoder: {e}")))?;
        for yuv in remaining {
            writer.write(&yuv)?;
        }
        let native_size = writer
            .native_size
            .ok_or_else(|| video_err(video, "no frame could be decoded"))?;
        let frame_rate_hz = container_rate.unwrap_or(camera.frame_rate_hz);
        camera.check_image_size(camera_path, native_size, video)?;
        let k = Intrinsics::new(camera.fx, camera.fy, camera.cx, camera.cy)?;
        let scaled = resized_intrinsics(&k, native_size, resolution)?;
        let folder_camera = CameraToml {
            fx: scaled.fx,
            fy: scaled.fy,
            cx: scaled.cx,
            cy: scaled.cy,
            camera_height_m: camera.camera_height_m,
            frame_rate_hz,
            width: Some(resolution.width),
            height: Some(resolution.height),
        };
        let text = toml::to_string(&folder_camera).map_err(|e| DataError::Invalid {
            what: "camera.toml",
            message: e.to_string(),
        })?;
        monoscale_geom::write_atomic(&out_dir.join(CAMERA_TOML), text.as_bytes())?;
        Ok(VideoFrames {
            frames: writer.written,
            native_size,
            frame_rate_hz,
        })
    }

    /// Feeds the first H.264 track of an MP4/MOV file to `decoder`; returns the track's frame
    /// rate (samples over its duration) when it has a duration.
    fn decode_mp4(
        video: &Path,
        decoder: &mut Decoder,
        writer: &mut FrameWriter,
    ) -> Result<Option<f64>, DataError> {
        let file = std::fs::File::open(video).map_err(|e| DataError::io(video.to_path_buf(), e))?;
        let size = file
            .metadata()
            .map_err(|e| DataError::io(video.to_path_buf(), e))?
            .len();
        let mut mp4 = mp4::Mp4Reader::read_header(BufReader::new(file), size)
            .map_err(|e| video_err(video, format!("not a readable MP4/MOV file: {e}")))?;
        let track = mp4
            .tracks()
            .values()
            .find(|t| matches!(t.media_type(), Ok(mp4::MediaType::H264)))
            .ok_or_else(|| {
                video_err(
                    video,
                    "no H.264 video track (H.265/VP9 are not decoded: re-encode with \
                     `ffmpeg -i IN -c:v libx264 out.mp4`)",
                )
            })?;
        let track_id = track.track_id();
        let samples = track.sample_count();
        let seconds = track.duration().as_secs_f64();
        let rate = (seconds > 0.0 && samples > 0).then(|| f64::from(samples) / seconds);
        let length_size = track
            .trak
            .mdia
            .minf
            .stbl
            .stsd
            .avc1
            .as_ref()
            .map_or(4, |avc1| {
                usize::from(avc1.avcc.length_size_minus_one & 3) + 1
            });
        let mut parameter_sets = Vec::new();
        for set in [
            track.sequence_parameter_set(),
            track.picture_parameter_set(),
        ] {
            let set = set.map_err(|e| video_err(video, format!("H.264 parameter sets: {e}")))?;
            parameter_sets.extend_from_slice(&[0, 0, 0, 1]);
            parameter_sets.extend_from_slice(set);
        }
        decode_packet(decoder, &parameter_sets, writer)?;
        let mut annex_b = Vec::new();
        for sample_id in 1..=samples {
            let sample = mp4
                .read_sample(track_id, sample_id)
                .map_err(|e| video_err(video, format!("sample {sample_id}: {e}")))?;
            let Some(sample) = sample else { continue };
            annex_b.clear();
            to_annex_b(&sample.bytes, length_size, &mut annex_b)
                .map_err(|m| video_err(video, format!("sample {sample_id}: {m}")))?;
            decode_packet(decoder, &annex_b, writer)?;
        }
        Ok(rate)
    }

    /// Length-prefixed NAL units (MP4's form) as start-code-prefixed ones (Annex B, what the
    /// decoder reads).
    pub(super) fn to_annex_b(
        sample: &[u8],
        length_size: usize,
        out: &mut Vec<u8>,
    ) -> Result<(), String> {
        let mut rest = sample;
        while !rest.is_empty() {
            if rest.len() < length_size {
                return Err(format!("{} bytes left, less than a NAL length", rest.len()));
            }
            let (prefix, tail) = rest.split_at(length_size);
            let length = prefix
                .iter()
                .fold(0usize, |acc, &b| (acc << 8) | usize::from(b));
            if length > tail.len() {
                return Err(format!(
                    "a NAL unit of {length} bytes with {} left",
                    tail.len()
                ));
            }
            out.extend_from_slice(&[0, 0, 0, 1]);
            out.extend_from_slice(&tail[..length]);
            rest = &tail[length..];
        }
        Ok(())
    }

    /// Decodes one packet; a picture that comes out is written.
    fn decode_packet(
        decoder: &mut Decoder,
        packet: &[u8],
        writer: &mut FrameWriter,
    ) -> Result<(), DataError> {
        match decoder.decode(packet) {
            Ok(Some(yuv)) => writer.write(&yuv),
            Ok(None) => Ok(()),
            Err(e) => Err(video_err(
                &writer.video,
                format!(
                    "cannot decode the stream after {} frames ({e}); OpenH264 decodes H.264 \
                     without B-frames: re-encode with `ffmpeg -i IN -c:v libx264 -bf 0 out.mp4`",
                    writer.written
                ),
            )),
        }
    }

    /// Writes decoded pictures as numbered PNGs at the network's size.
    struct FrameWriter {
        out_dir: PathBuf,
        resolution: Resolution,
        written: usize,
        native_size: Option<(u32, u32)>,
        video: PathBuf,
    }

    impl FrameWriter {
        fn write(&mut self, yuv: &DecodedYUV<'_>) -> Result<(), DataError> {
            let (w, h) = yuv.dimensions();
            let size = (w as u32, h as u32);
            match self.native_size {
                None => self.native_size = Some(size),
                Some(first) if first != size => {
                    return Err(video_err(
                        &self.video,
                        format!(
                            "frame {} is {w}x{h}, the first was {}x{}",
                            self.written, first.0, first.1
                        ),
                    ));
                }
                Some(_) => {}
            }
            let mut rgb = vec![0; yuv.rgb8_len()];
            yuv.write_rgb8(&mut rgb);
            let native = RgbImage::from_raw(size.0, size.1, rgb)
                .ok_or_else(|| video_err(&self.video, "a decoded frame of the wrong length"))?;
            let path = self.out_dir.join(format!("{:06}.png", self.written));
            resize_rgb8(&native, self.resolution)
                .save(&path)
                .map_err(|source| DataError::Image { path, source })?;
            self.written += 1;
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn videos_are_told_by_their_extension() {
        assert!(is_video(Path::new("drive.MP4")));
        assert!(is_video(Path::new("a/b/stream.h264")));
        assert!(!is_video(Path::new("frame.png")));
        assert!(!is_video(Path::new("folder")));
    }

    #[cfg(feature = "video")]
    #[test]
    fn length_prefixed_units_become_start_coded() {
        let mut out = Vec::new();
        decode::to_annex_b(&[0, 0, 0, 2, 0x67, 1, 0, 0, 0, 1, 0x68], 4, &mut out).unwrap();
        assert_eq!(out, [0, 0, 0, 1, 0x67, 1, 0, 0, 0, 1, 0x68]);
        let err = decode::to_annex_b(&[0, 0, 0, 9, 0x65], 4, &mut Vec::new()).unwrap_err();
        assert!(err.contains("9 bytes with 1 left"), "{err}");
    }
}
