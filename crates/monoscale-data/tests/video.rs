//! Video input (`--features video`): frames encoded here with OpenH264, as a raw Annex B
//! stream and muxed into MP4, decode back into a folder of frames at the network's size with
//! the camera rescaled, close to what went in; other containers and broken files are clear
//! errors.
#![cfg(feature = "video")]

use std::path::Path;

use image::RgbImage;
use monoscale_data::folder::{CameraToml, read_camera_toml};
use monoscale_data::resize::{Resolution, resize_rgb8};
use monoscale_data::video::extract_video_frames;
use openh264::encoder::Encoder;
use openh264::formats::{RgbSliceU8, YUVBuffer};
use openh264::nal_units;

const W: u32 = 128;
const H: u32 = 96;
const FRAMES: usize = 12;

/// A gradient with a bright square that moves right by 4 pixels a frame.
fn frame(k: usize) -> RgbImage {
    RgbImage::from_fn(W, H, |x, y| {
        let inside = (x as usize).abs_diff(20 + 4 * k) < 10 && y.abs_diff(48) < 10;
        if inside {
            image::Rgb([240, 240, 60])
        } else {
            image::Rgb([(x * 2) as u8, (y * 2) as u8, 90])
        }
    })
}

/// Each frame's Annex B bitstream.
fn encoded() -> Vec<Vec<u8>> {
    let mut encoder = Encoder::new().unwrap();
    (0..FRAMES)
        .map(|k| {
            let rgb = frame(k);
            let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(
                rgb.as_raw(),
                (W as usize, H as usize),
            ));
            encoder.encode(&yuv).unwrap().to_vec()
        })
        .collect()
}

/// A NAL unit without its start code or trailing zero bytes.
fn payload(nal: &[u8]) -> &[u8] {
    let start = nal.iter().position(|&b| b == 1).unwrap() + 1;
    let end = nal.iter().rposition(|&b| b != 0).unwrap() + 1;
    &nal[start..end]
}

/// The frames as H.264 in an MP4 file at 10 Hz.
fn write_mp4(path: &Path, streams: &[Vec<u8>]) {
    let nal_type = |nal: &[u8]| payload(nal)[0] & 0x1f;
    let first: Vec<&[u8]> = nal_units(&streams[0]).collect();
    let sps = payload(first.iter().find(|n| nal_type(n) == 7).unwrap()).to_vec();
    let pps = payload(first.iter().find(|n| nal_type(n) == 8).unwrap()).to_vec();
    let config = mp4::Mp4Config {
        major_brand: "isom".parse().unwrap(),
        minor_version: 512,
        compatible_brands: vec!["isom".parse().unwrap(), "avc1".parse().unwrap()],
        timescale: 1000,
    };
    let file = std::fs::File::create(path).unwrap();
    let mut writer = mp4::Mp4Writer::write_start(file, &config).unwrap();
    writer
        .add_track(&mp4::TrackConfig {
            track_type: mp4::TrackType::Video,
            timescale: 1000,
            language: "und".into(),
            media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
                width: W as u16,
                height: H as u16,
                seq_param_set: sps,
                pic_param_set: pps,
            }),
        })
        .unwrap();
    for (k, stream) in streams.iter().enumerate() {
        let mut bytes = Vec::new();
        for nal in nal_units(stream).filter(|n| !matches!(nal_type(n), 7 | 8)) {
            let p = payload(nal);
            bytes.extend_from_slice(&(p.len() as u32).to_be_bytes());
            bytes.extend_from_slice(p);
        }
        let sample = mp4::Mp4Sample {
            start_time: 100 * k as u64,
            duration: 100,
            rendering_offset: 0,
            is_sync: k == 0,
            bytes: bytes.into(),
        };
        writer.write_sample(1, &sample).unwrap();
    }
    writer.write_end().unwrap();
}

fn camera() -> CameraToml {
    CameraToml {
        fx: 100.0,
        fy: 100.0,
        cx: 63.5,
        cy: 47.5,
        camera_height_m: 1.5,
        frame_rate_hz: 5.0,
        width: Some(W),
        height: Some(H),
    }
}

/// Mean absolute difference of two images of one size, in 0..255.
fn mean_abs_diff(a: &RgbImage, b: &RgbImage) -> f64 {
    let total: u64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| u64::from(x.abs_diff(*y)))
        .sum();
    total as f64 / a.as_raw().len() as f64
}

/// Checks a folder extracted at 64x48: every frame there and close to the original resized,
/// the camera rescaled by one half.
fn check_folder(dir: &Path, frame_rate_hz: f64) {
    let small = Resolution {
        width: 64,
        height: 48,
    };
    for k in [0, FRAMES / 2, FRAMES - 1] {
        let decoded = image::open(dir.join(format!("{k:06}.png")))
            .unwrap()
            .to_rgb8();
        assert_eq!(decoded.dimensions(), (64, 48));
        let diff = mean_abs_diff(&decoded, &resize_rgb8(&frame(k), small));
        assert!(diff < 8.0, "frame {k}: mean abs difference {diff}");
    }
    assert!(!dir.join(format!("{FRAMES:06}.png")).exists());
    let cam = read_camera_toml(&dir.join("camera.toml")).unwrap();
    // Pixel centres: c maps to (c + 0.5) * s - 0.5 with s = 1/2.
    assert!(
        (cam.fx - 50.0).abs() < 1e-9 && (cam.cx - 31.5).abs() < 1e-9,
        "{cam:?}"
    );
    assert!((cam.frame_rate_hz - frame_rate_hz).abs() < 1e-9, "{cam:?}");
    assert_eq!(cam.camera_height_m, 1.5);
}

#[test]
fn raw_h264_and_mp4_decode_into_a_folder_of_frames() {
    let dir = tempfile::tempdir().unwrap();
    let streams = encoded();
    let small = Resolution {
        width: 64,
        height: 48,
    };

    let raw = dir.path().join("drive.h264");
    std::fs::write(&raw, streams.concat()).unwrap();
    let out = dir.path().join("raw");
    std::fs::create_dir(&out).unwrap();
    let got =
        extract_video_frames(&raw, (&camera(), Path::new("camera.toml")), small, &out).unwrap();
    assert_eq!((got.frames, got.native_size), (FRAMES, (W, H)));
    check_folder(&out, 5.0); // a raw stream has no timing: the camera file's rate

    let mp4 = dir.path().join("drive.mp4");
    write_mp4(&mp4, &streams);
    let out = dir.path().join("mp4");
    std::fs::create_dir(&out).unwrap();
    let got =
        extract_video_frames(&mp4, (&camera(), Path::new("camera.toml")), small, &out).unwrap();
    assert_eq!(got.frames, FRAMES);
    check_folder(&out, 10.0); // the container's: 12 samples over 1.2 s
}

/// The error `extract_video_frames` gives for `video` with `camera` (read from `toml`).
fn refusal(video: &Path, camera: &CameraToml, toml: &str) -> String {
    let small = Resolution {
        width: 64,
        height: 48,
    };
    let out = video.with_extension("frames");
    std::fs::create_dir_all(&out).unwrap();
    extract_video_frames(video, (camera, Path::new(toml)), small, &out)
        .unwrap_err()
        .to_string()
}

#[test]
fn other_containers_and_broken_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    };
    let err = refusal(&write("drive.mkv", b"not read"), &camera(), "camera.toml");
    assert!(
        err.contains("drive.mkv: the .mkv container is not read"),
        "{err}"
    );
    let err = refusal(&write("broken.mp4", &[7u8; 300]), &camera(), "camera.toml");
    assert!(
        err.contains("broken.mp4: not a readable MP4/MOV file"),
        "{err}"
    );
    let err = refusal(&write("empty.h264", &[]), &camera(), "camera.toml");
    assert!(err.contains("no frame could be decoded"), "{err}");
    // Intrinsics for another size than the video's.
    let other = CameraToml {
        width: Some(2 * W),
        height: Some(2 * H),
        ..camera()
    };
    let err = refusal(
        &write("drive.h264", &encoded().concat()),
        &other,
        "cam.toml",
    );
    assert!(
        err.contains("cam.toml") && err.contains("for 256x192 images, but"),
        "{err}"
    );
}
