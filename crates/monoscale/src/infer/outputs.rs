//! The files `monoscale infer` writes per frame, each atomically: metric depth as a 16-bit PNG
//! (metres × 256, KITTI's convention), a colour-mapped picture, the plane mask, and on request
//! a float `.npy` and a coloured point cloud in metres (PLY).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;
use image::RgbImage;
use monoscale_data::depth::{DepthMap, write_depth_png};
use monoscale_data::picture::{depth_image, write_mask_png, write_png};
use monoscale_geom::nalgebra::Point2;
use monoscale_geom::{Intrinsics, write_atomic};

/// The per-frame folders under the output folder.
pub const FOLDERS: [&str; 5] = ["depth", "depth_colour", "mask", "npy", "ply"];

/// What to write besides depth PNGs, pictures and masks.
#[derive(Debug, Clone, Copy)]
pub struct Extras {
    /// `npy/NAME.npy`: depth in metres, float32, `H x W`.
    pub npy: bool,
    /// `ply/NAME.ply`: a coloured point cloud in metres (camera frame).
    pub ply: bool,
    /// Points at or beyond this depth (the net's far limit: sky) are left out of the cloud.
    pub max_depth_m: f32,
}

/// Writes every output of one frame named `name` (no extension) into `out`.
pub fn write_frame(
    out: &Path,
    name: &str,
    rgb: &RgbImage,
    depth_m: &[f32],
    mask: Option<&[f32]>,
    intrinsics: &Intrinsics,
    extras: Extras,
) -> anyhow::Result<()> {
    let (w, h) = rgb.dimensions();
    let file = |folder: &str, ext: &str| out.join(folder).join(format!("{name}.{ext}"));
    write_depth_png(
        &file("depth", "png"),
        &DepthMap {
            width: w as usize,
            height: h as usize,
            depth_m: depth_m.to_vec(),
        },
    )?;
    write_png(&file("depth_colour", "png"), &depth_image(depth_m, w, h)?)?;
    if let Some(mask) = mask {
        write_mask_png(&file("mask", "png"), mask, w, h)?;
    }
    if extras.npy {
        write_npy(&file("npy", "npy"), depth_m, (h, w))?;
    }
    if extras.ply {
        write_ply(
            &file("ply", "ply"),
            rgb,
            depth_m,
            intrinsics,
            extras.max_depth_m,
        )?;
    }
    Ok(())
}

/// `H x W` float32 depth as a NumPy file.
fn write_npy(path: &Path, depth_m: &[f32], (h, w): (u32, u32)) -> anyhow::Result<()> {
    use npyz::WriterBuilder as _;
    let mut bytes = Vec::new();
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&[u64::from(h), u64::from(w)])
        .writer(&mut bytes)
        .begin_nd()
        .with_context(|| format!("encoding {}", path.display()))?;
    writer.extend(depth_m.iter().copied())?;
    writer.finish()?;
    write_atomic(path, &bytes)?;
    Ok(())
}

/// The pixels nearer than `max_depth_m` back-projected into the camera frame (x right, y down,
/// z forward, metres) with their colours, as a binary little-endian PLY (a header of a few
/// text lines and fixed-size records: no crate needed).
fn write_ply(
    path: &Path,
    rgb: &RgbImage,
    depth_m: &[f32],
    k: &Intrinsics,
    max_depth_m: f32,
) -> anyhow::Result<()> {
    let w = rgb.width() as usize;
    let mut body = Vec::new();
    let mut count = 0usize;
    for (i, &d) in depth_m.iter().enumerate() {
        if !(d.is_finite() && d > 0.0 && d < max_depth_m) {
            continue;
        }
        let pixel = Point2::new((i % w) as f64, (i / w) as f64);
        let p = k.backproject(&pixel, f64::from(d));
        for coordinate in [p.x, p.y, p.z] {
            body.extend_from_slice(&(coordinate as f32).to_le_bytes());
        }
        body.extend_from_slice(&rgb.get_pixel((i % w) as u32, (i / w) as u32).0);
        count += 1;
    }
    let mut header = String::new();
    let _ = write!(
        header,
        "ply\nformat binary_little_endian 1.0\ncomment monoscale metric depth, camera frame, metres\n\
         element vertex {count}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    );
    let mut bytes = header.into_bytes();
    bytes.extend_from_slice(&body);
    write_atomic(path, &bytes)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_writes_depth_pictures_npy_and_a_cloud_without_sky() {
        let dir = tempfile::tempdir().unwrap();
        for f in FOLDERS {
            std::fs::create_dir_all(dir.path().join(f)).unwrap();
        }
        let rgb = RgbImage::from_pixel(4, 2, image::Rgb([10, 20, 30]));
        // Two sky pixels at the far limit.
        let depth = [5.0, 6.0, 80.0, 80.0, 2.0, 3.0, 4.0, 7.5];
        let k = Intrinsics::new(2.0, 2.0, 1.5, 0.5).unwrap();
        let extras = Extras {
            npy: true,
            ply: true,
            max_depth_m: 80.0,
        };
        write_frame(
            dir.path(),
            "000007",
            &rgb,
            &depth,
            Some(&[0.5; 8]),
            &k,
            extras,
        )
        .unwrap();
        let back =
            monoscale_data::depth::read_depth_png(&dir.path().join("depth/000007.png")).unwrap();
        assert_eq!(back.depth_m, depth.to_vec());
        let ply = std::fs::read(dir.path().join("ply/000007.ply")).unwrap();
        let text = String::from_utf8_lossy(&ply);
        assert!(text.contains("element vertex 6\n"), "{text}");
        let body = &ply[text.find("end_header\n").unwrap() + 11..];
        assert_eq!(body.len(), 6 * 15);
        // Every point is its pixel back-projected: ((u - cx) z / fx, (v - cy) z / fy, z),
        // in row-major order without the two sky pixels, with the pixel's colour.
        let kept = [
            (0, 0, 5.0),
            (1, 0, 6.0),
            (0, 1, 2.0),
            (1, 1, 3.0),
            (2, 1, 4.0),
            (3, 1, 7.5),
        ];
        for (point, &(u, v, z)) in body.chunks_exact(15).zip(&kept) {
            let xyz: Vec<f32> = point[..12]
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
                .collect();
            let expected = [(u as f32 - 1.5) * z / 2.0, (v as f32 - 0.5) * z / 2.0, z];
            for (got, want) in xyz.iter().zip(expected) {
                assert!((got - want).abs() < 1e-5, "pixel ({u}, {v}): {xyz:?}");
            }
            assert_eq!(&point[12..15], &[10, 20, 30]);
        }
        let npy = std::fs::read(dir.path().join("npy/000007.npy")).unwrap();
        let array = npyz::NpyFile::new(&npy[..]).unwrap();
        assert_eq!(array.shape(), &[2, 4]);
        assert_eq!(array.into_vec::<f32>().unwrap(), depth.to_vec());
        assert!(dir.path().join("mask/000007.png").is_file());
    }
}
