//! Training augmentation (docs/architecture.md, "Reference parameters"): colour jitter with p = 0.5
//! (brightness, contrast, saturation 0.2; hue 0.1) for the network-input copies only, and a
//! horizontal flip with p = 0.5 applied identically to the three frames, their flow and the
//! intrinsics (`cx -> W - 1 - cx`, pixel centres at integers). Draws come from a seeded generator, so a seed fixes them.

use rand::{RngExt, SeedableRng, rngs::StdRng};

use crate::image_buf::ImageF32;

/// Augmentation strengths and probabilities; the defaults are the reference's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AugmentParams {
    /// Probability of colour jitter per sample.
    pub jitter_prob: f64,
    /// Brightness factor drawn from `[1 - b, 1 + b]`.
    pub brightness: f32,
    /// Contrast factor drawn from `[1 - c, 1 + c]`.
    pub contrast: f32,
    /// Saturation factor drawn from `[1 - s, 1 + s]`.
    pub saturation: f32,
    /// Hue shift drawn from `[-h, h]`, in turns (1 = 360 degrees).
    pub hue: f32,
    /// Probability of a horizontal flip per sample.
    pub flip_prob: f64,
}

impl Default for AugmentParams {
    fn default() -> Self {
        Self {
            jitter_prob: 0.5,
            brightness: 0.2,
            contrast: 0.2,
            saturation: 0.2,
            hue: 0.1,
            flip_prob: 0.5,
        }
    }
}

impl AugmentParams {
    /// No augmentation at all (evaluation).
    pub fn none() -> Self {
        Self {
            jitter_prob: 0.0,
            flip_prob: 0.0,
            ..Self::default()
        }
    }

    /// Draws one sample's augmentation from a generator seeded with `seed`.
    pub fn draw(&self, seed: u64) -> AugmentDraw {
        let mut rng = StdRng::seed_from_u64(seed);
        let flip = rng.random_bool(self.flip_prob.clamp(0.0, 1.0));
        let jitter = rng.random_bool(self.jitter_prob.clamp(0.0, 1.0)).then(|| {
            let mut factor = |spread: f32| 1.0 + spread * (2.0 * rng.random::<f32>() - 1.0);
            let brightness = factor(self.brightness);
            let contrast = factor(self.contrast);
            let saturation = factor(self.saturation);
            let hue = self.hue * (2.0 * rng.random::<f32>() - 1.0);
            // A random order of the four operations (Fisher-Yates).
            let mut order = [
                JitterOp::Brightness,
                JitterOp::Contrast,
                JitterOp::Saturation,
                JitterOp::Hue,
            ];
            for i in (1..order.len()).rev() {
                order.swap(i, rng.random_range(0..=i));
            }
            ColorJitter {
                brightness,
                contrast,
                saturation,
                hue,
                order,
            }
        });
        AugmentDraw { flip, jitter }
    }
}

/// One sample's augmentation: the same for all of its frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AugmentDraw {
    /// Mirror the frames (and flow, and intrinsics) left to right.
    pub flip: bool,
    /// Colour jitter for the network-input copies, if any.
    pub jitter: Option<ColorJitter>,
}

/// One of the four colour operations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JitterOp {
    /// Multiply by the brightness factor.
    Brightness,
    /// Blend with the mean grey level.
    Contrast,
    /// Blend with the per-pixel grey level.
    Saturation,
    /// Rotate the hue.
    Hue,
}

/// Drawn colour-jitter factors, applied in `order`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColorJitter {
    /// Brightness factor.
    pub brightness: f32,
    /// Contrast factor.
    pub contrast: f32,
    /// Saturation factor.
    pub saturation: f32,
    /// Hue shift, turns.
    pub hue: f32,
    /// Order of application.
    pub order: [JitterOp; 4],
}

const LUMA: [f32; 3] = [0.299, 0.587, 0.114];

impl ColorJitter {
    /// The jittered copy of an RGB image in [0, 1] (results clamped to [0, 1]); the input is
    /// left untouched so the losses still see the original frames.
    pub fn apply(&self, image: &ImageF32) -> ImageF32 {
        let mut out = image.clone();
        if out.channels != 3 {
            return out;
        }
        let n = out.width * out.height;
        for op in self.order {
            let (r, rest) = out.data.split_at_mut(n);
            let (g, b) = rest.split_at_mut(n);
            match op {
                JitterOp::Brightness => {
                    for x in out_iter(r, g, b) {
                        *x.0 = (*x.0 * self.brightness).clamp(0.0, 1.0);
                        *x.1 = (*x.1 * self.brightness).clamp(0.0, 1.0);
                        *x.2 = (*x.2 * self.brightness).clamp(0.0, 1.0);
                    }
                }
                JitterOp::Contrast => {
                    let mean = if n == 0 {
                        0.0
                    } else {
                        (0..n).map(|i| luma(r[i], g[i], b[i])).sum::<f32>() / n as f32
                    };
                    let c = self.contrast;
                    for x in out_iter(r, g, b) {
                        *x.0 = (c * *x.0 + (1.0 - c) * mean).clamp(0.0, 1.0);
                        *x.1 = (c * *x.1 + (1.0 - c) * mean).clamp(0.0, 1.0);
                        *x.2 = (c * *x.2 + (1.0 - c) * mean).clamp(0.0, 1.0);
                    }
                }
                JitterOp::Saturation => {
                    let s = self.saturation;
                    for x in out_iter(r, g, b) {
                        let grey = luma(*x.0, *x.1, *x.2);
                        *x.0 = (s * *x.0 + (1.0 - s) * grey).clamp(0.0, 1.0);
                        *x.1 = (s * *x.1 + (1.0 - s) * grey).clamp(0.0, 1.0);
                        *x.2 = (s * *x.2 + (1.0 - s) * grey).clamp(0.0, 1.0);
                    }
                }
                JitterOp::Hue => {
                    for x in out_iter(r, g, b) {
                        let (h, s, v) = rgb_to_hsv(*x.0, *x.1, *x.2);
                        let (r2, g2, b2) = hsv_to_rgb((h + self.hue).rem_euclid(1.0), s, v);
                        (*x.0, *x.1, *x.2) = (r2, g2, b2);
                    }
                }
            }
        }
        out
    }
}

fn out_iter<'a>(
    r: &'a mut [f32],
    g: &'a mut [f32],
    b: &'a mut [f32],
) -> impl Iterator<Item = (&'a mut f32, &'a mut f32, &'a mut f32)> {
    r.iter_mut()
        .zip(g.iter_mut())
        .zip(b.iter_mut())
        .map(|((r, g), b)| (r, g, b))
}

fn luma(r: f32, g: f32, b: f32) -> f32 {
    LUMA[0] * r + LUMA[1] * g + LUMA[2] * b
}

/// RGB in [0, 1] to (hue in turns [0, 1), saturation, value).
fn rgb_to_hsv(r: f32, g: f32, b: f32) -> (f32, f32, f32) {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    let s = if max > 0.0 { delta / max } else { 0.0 };
    if delta <= f32::EPSILON {
        return (0.0, s, max);
    }
    let h = if max == r {
        ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        (b - r) / delta + 2.0
    } else {
        (r - g) / delta + 4.0
    };
    (h / 6.0, s, max)
}

/// (hue in turns, saturation, value) to RGB in [0, 1].
fn hsv_to_rgb(h: f32, s: f32, v: f32) -> (f32, f32, f32) {
    let h6 = (h.rem_euclid(1.0) * 6.0).min(6.0 - f32::EPSILON);
    let sector = h6.floor();
    let f = h6 - sector;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match sector as u8 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_image() -> ImageF32 {
        let mut img = ImageF32::zeros(3, 2, 3);
        for (i, x) in img.data.iter_mut().enumerate() {
            *x = (i as f32 * 0.37).fract();
        }
        img
    }

    #[test]
    fn draws_are_seeded_and_have_the_stated_probabilities() {
        let p = AugmentParams::default();
        assert_eq!(p.draw(7), p.draw(7));
        let draws: Vec<AugmentDraw> = (0..2000).map(|s| p.draw(s)).collect();
        let flips = draws.iter().filter(|d| d.flip).count() as f64 / 2000.0;
        let jitters = draws.iter().filter(|d| d.jitter.is_some()).count() as f64 / 2000.0;
        assert!(
            (flips - 0.5).abs() < 0.05 && (jitters - 0.5).abs() < 0.05,
            "{flips} {jitters}"
        );
        for j in draws.iter().filter_map(|d| d.jitter) {
            assert!((0.8..=1.2).contains(&j.brightness) && (-0.1..=0.1).contains(&j.hue));
        }
        assert!(
            AugmentParams::none().draw(3)
                == AugmentDraw {
                    flip: false,
                    jitter: None
                }
        );
    }

    #[test]
    fn hsv_round_trips_and_identity_jitter_is_identity() {
        for &(r, g, b) in &[
            (0.2, 0.5, 0.9),
            (1.0, 0.0, 0.0),
            (0.3, 0.3, 0.3),
            (0.9, 0.8, 0.1),
        ] {
            let (h, s, v) = rgb_to_hsv(r, g, b);
            let (r2, g2, b2) = hsv_to_rgb(h, s, v);
            assert!((r - r2).abs() < 1e-5 && (g - g2).abs() < 1e-5 && (b - b2).abs() < 1e-5);
        }
        let img = test_image();
        let identity = ColorJitter {
            brightness: 1.0,
            contrast: 1.0,
            saturation: 1.0,
            hue: 0.0,
            order: [
                JitterOp::Hue,
                JitterOp::Brightness,
                JitterOp::Contrast,
                JitterOp::Saturation,
            ],
        };
        let out = identity.apply(&img);
        for (a, b) in out.data.iter().zip(&img.data) {
            assert!((a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn brightness_scales_and_saturation_zero_is_grey() {
        let img = test_image();
        let mut j = ColorJitter {
            brightness: 0.5,
            contrast: 1.0,
            saturation: 1.0,
            hue: 0.0,
            order: [
                JitterOp::Brightness,
                JitterOp::Contrast,
                JitterOp::Saturation,
                JitterOp::Hue,
            ],
        };
        let out = j.apply(&img);
        assert!((out.data[4] - img.data[4] * 0.5).abs() < 1e-6);
        j.brightness = 1.0;
        j.saturation = 0.0;
        let grey = j.apply(&img);
        let n = 6;
        assert!((grey.data[1] - grey.data[n + 1]).abs() < 1e-6);
        assert!((grey.data[1] - grey.data[2 * n + 1]).abs() < 1e-6);
    }
}
