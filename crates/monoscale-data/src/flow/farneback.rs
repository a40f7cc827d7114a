//! Farnebäck's two-frame motion estimation (G. Farnebäck, "Two-Frame Motion Estimation Based
//! on Polynomial Expansion", SCIA 2003), written to reproduce `cv2.calcOpticalFlowFarneback`
//! with `flags = 0` (box-filtered update, no initial flow).
//!
//! Per pyramid level (coarse to fine): both images are blurred and resized to the level, each
//! neighbourhood is fitted with a quadratic polynomial `x^T A x + b^T x + c` (section 2), the
//! flow `d` solves `A d = -Δb / 2` in the least-squares sense over a window (sections 3-4,
//! with `A = (A1 + A2) / 2` taken at the displaced position), iterated, and the result seeds
//! the next finer level.

use monoscale_geom::nalgebra::Matrix6;

use super::Flow;
use super::filters::{gaussian_kernel, resize_bilinear, separable_blur};
use crate::DataError;

/// Levels coarser than this many pixels on a side are not built (as in OpenCV).
const MIN_LEVEL_SIDE: f64 = 32.0;
/// Added to the 2x2 determinant so flat regions solve to zero flow instead of dividing by 0
/// (OpenCV's value, in grey levels on the 0..255 scale).
const DET_EPSILON: f64 = 1e-3;
/// Rows and columns this close to the border are down-weighted in the update matrices.
const BORDER: usize = 5;
/// The down-weighting factors for the outermost `BORDER` pixels (OpenCV's values).
const BORDER_WEIGHTS: [f32; BORDER] = [0.14, 0.14, 0.4472, 0.4472, 0.4472];

/// Farnebäck parameters; the defaults are those of docs/architecture.md, "Reference parameters".
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FarnebackParams {
    /// Scale between pyramid levels (0.5: each level halves the image).
    pub pyr_scale: f64,
    /// Pyramid levels above the full-resolution one (fewer when a level would be < 32 px).
    pub levels: usize,
    /// Side of the box window over which the displacement equations are averaged.
    pub win_size: usize,
    /// Iterations per pyramid level.
    pub iterations: usize,
    /// Half-size of the polynomial-expansion neighbourhood (`2 n + 1` taps).
    pub poly_n: usize,
    /// Standard deviation of the Gaussian applicability of the polynomial expansion.
    pub poly_sigma: f64,
}

impl Default for FarnebackParams {
    fn default() -> Self {
        Self {
            pyr_scale: 0.5,
            levels: 3,
            win_size: 15,
            iterations: 3,
            poly_n: 5,
            poly_sigma: 1.2,
        }
    }
}

impl FarnebackParams {
    fn validate(&self) -> Result<(), DataError> {
        let bad = |message: String| {
            Err(DataError::Invalid {
                what: "Farneback parameters",
                message,
            })
        };
        if !(self.pyr_scale > 0.0 && self.pyr_scale < 1.0) {
            return bad(format!(
                "pyr_scale must be in (0, 1), got {}",
                self.pyr_scale
            ));
        }
        if self.win_size < 1 || self.win_size.is_multiple_of(2) {
            return bad(format!(
                "win_size must be odd and positive, got {}",
                self.win_size
            ));
        }
        if self.poly_n < 1 || !(self.poly_sigma.is_finite() && self.poly_sigma >= 0.0) {
            return bad(format!(
                "poly_n must be >= 1 and poly_sigma >= 0, got {} and {}",
                self.poly_n, self.poly_sigma
            ));
        }
        Ok(())
    }
}

/// Dense flow from `prev` to `next`: grayscale planes of `width x height` on the 0..255 scale
/// (as `cv2` sees 8-bit images; see [`crate::image_buf::gray_from_rgb8`]).
pub fn farneback(
    prev: &[f32],
    next: &[f32],
    width: usize,
    height: usize,
    params: &FarnebackParams,
) -> Result<Flow, DataError> {
    params.validate()?;
    let n = width * height;
    if prev.len() != n || next.len() != n || width < 2 || height < 2 {
        return Err(DataError::Invalid {
            what: "flow input",
            message: format!(
                "two {width}x{height} planes (at least 2x2) expected, got {} and {} values",
                prev.len(),
                next.len()
            ),
        });
    }
    let mut levels = 0;
    let mut scale = 1.0;
    while levels < params.levels {
        scale *= params.pyr_scale;
        if width as f64 * scale < MIN_LEVEL_SIDE || height as f64 * scale < MIN_LEVEL_SIDE {
            break;
        }
        levels += 1;
    }
    let poly = PolyBasis::new(params.poly_n, params.poly_sigma);

    let mut flow: Option<(Vec<f32>, usize, usize)> = None; // interleaved (u, v), width, height
    for level in (0..=levels).rev() {
        let scale = params.pyr_scale.powi(level as i32);
        let sigma = (1.0 / scale - 1.0) * 0.5;
        let smooth_size = (((sigma * 5.0).round_ties_even() as usize) | 1).max(3);
        let lw = (width as f64 * scale).round_ties_even() as usize;
        let lh = (height as f64 * scale).round_ties_even() as usize;
        let kernel = gaussian_kernel(smooth_size, sigma);

        let mut d = match flow.take() {
            None => vec![0.0f32; 2 * lw * lh],
            Some((prev_flow, pw, ph)) => {
                upsample_flow(&prev_flow, pw, ph, lw, lh, params.pyr_scale)
            }
        };
        let expand = |img: &[f32]| {
            let blurred = separable_blur(img, width, height, &kernel);
            let resized = resize_bilinear(&blurred, width, height, lw, lh);
            poly.expand(&resized, lw, lh)
        };
        let r0 = expand(prev);
        let r1 = expand(next);
        let mut m = update_matrices(&r0, &r1, &d, lw, lh);
        for it in 0..params.iterations {
            d = solve_blurred(&m, lw, lh, params.win_size);
            if it + 1 < params.iterations {
                m = update_matrices(&r0, &r1, &d, lw, lh);
            }
        }
        flow = Some((d, lw, lh));
    }
    let (d, _, _) = flow.unwrap_or_default();
    Ok(Flow {
        width,
        height,
        u: d.iter().step_by(2).copied().collect(),
        v: d.iter().skip(1).step_by(2).copied().collect(),
    })
}

/// Resizes an interleaved flow to the finer level and rescales it by `1 / pyr_scale`.
fn upsample_flow(d: &[f32], w: usize, h: usize, lw: usize, lh: usize, pyr_scale: f64) -> Vec<f32> {
    let factor = (1.0 / pyr_scale) as f32;
    let u: Vec<f32> = d.iter().step_by(2).copied().collect();
    let v: Vec<f32> = d.iter().skip(1).step_by(2).copied().collect();
    let u = resize_bilinear(&u, w, h, lw, lh);
    let v = resize_bilinear(&v, w, h, lw, lh);
    u.iter()
        .zip(&v)
        .flat_map(|(a, b)| [a * factor, b * factor])
        .collect()
}

/// The separable Gaussian-weighted polynomial basis of the expansion (section 2 of the paper):
/// 1-D kernels `g`, `x g`, `x^2 g` and the entries of the inverse Gram matrix needed to turn
/// the filter responses into polynomial coefficients.
struct PolyBasis {
    n: usize,
    g: Vec<f32>,
    xg: Vec<f32>,
    xxg: Vec<f32>,
    ig11: f64,
    ig03: f64,
    ig33: f64,
    ig55: f64,
}

impl PolyBasis {
    fn new(n: usize, sigma: f64) -> Self {
        let sigma = if sigma < f64::from(f32::EPSILON) {
            n as f64 * 0.3
        } else {
            sigma
        };
        let ni = n as isize;
        let raw: Vec<f32> = (-ni..=ni)
            .map(|x| (-((x * x) as f64) / (2.0 * sigma * sigma)).exp() as f32)
            .collect();
        let s: f64 = raw.iter().map(|&t| f64::from(t)).sum();
        let g: Vec<f32> = raw.iter().map(|&t| (f64::from(t) / s) as f32).collect();
        let xg: Vec<f32> = g.iter().zip(-ni..=ni).map(|(&t, x)| x as f32 * t).collect();
        let xxg: Vec<f32> = g
            .iter()
            .zip(-ni..=ni)
            .map(|(&t, x)| (x * x) as f32 * t)
            .collect();
        // Gram matrix of the basis (1, x, y, x^2, y^2, xy) under the applicability g(x) g(y).
        let mut gram = Matrix6::<f64>::zeros();
        for (gy, y) in g.iter().zip(-ni..=ni) {
            for (gx, x) in g.iter().zip(-ni..=ni) {
                let w = f64::from(*gy) * f64::from(*gx);
                let (x, y) = (x as f64, y as f64);
                gram[(0, 0)] += w;
                gram[(1, 1)] += w * x * x;
                gram[(3, 3)] += w * x.powi(4);
                gram[(5, 5)] += w * x * x * y * y;
            }
        }
        let g11 = gram[(1, 1)];
        for (r, c) in [(2, 2), (0, 3), (0, 4), (3, 0), (4, 0)] {
            gram[(r, c)] = g11;
        }
        gram[(4, 4)] = gram[(3, 3)];
        gram[(3, 4)] = gram[(5, 5)];
        gram[(4, 3)] = gram[(5, 5)];
        // Positive definite for any applicability with n >= 1, so the inverse exists.
        let inv = gram.try_inverse().unwrap_or_else(Matrix6::zeros);
        Self {
            n,
            g,
            xg,
            xxg,
            ig11: inv[(1, 1)],
            ig03: inv[(0, 3)],
            ig33: inv[(3, 3)],
            ig55: inv[(5, 5)],
        }
    }

    /// Polynomial coefficients per pixel, interleaved as
    /// `[b_y, b_x, a_yy, a_xx, a_xy]` (replicated borders).
    fn expand(&self, src: &[f32], width: usize, height: usize) -> Vec<f32> {
        let n = self.n;
        let c = n; // centre tap
        let mut out = vec![0.0f32; 5 * width * height];
        // Per row: vertical responses (g, x g, x^2 g) padded by n replicated pixels each side.
        let mut row = vec![0.0f32; 3 * (width + 2 * n)];
        let mut row64 = vec![0.0f64; row.len()];
        // Taps 0..=n of the kernels (symmetric), widened once.
        let g: Vec<f64> = self.g[c..].iter().map(|&t| f64::from(t)).collect();
        let xg: Vec<f64> = self.xg[c..].iter().map(|&t| f64::from(t)).collect();
        let xxg: Vec<f64> = self.xxg[c..].iter().map(|&t| f64::from(t)).collect();
        for y in 0..height {
            let base = &src[y * width..(y + 1) * width];
            for (x, &b) in base.iter().enumerate() {
                let o = 3 * (x + n);
                row[o] = b * self.g[c];
                row[o + 1] = 0.0;
                row[o + 2] = 0.0;
            }
            for k in 1..=n {
                let up = &src[y.saturating_sub(k) * width..][..width];
                let down = &src[(y + k).min(height - 1) * width..][..width];
                let (g0, g1, g2) = (self.g[c + k], self.xg[c + k], self.xxg[c + k]);
                for x in 0..width {
                    let o = 3 * (x + n);
                    let p = up[x] + down[x];
                    row[o] += g0 * p;
                    row[o + 1] += g1 * (down[x] - up[x]);
                    row[o + 2] += g2 * p;
                }
            }
            for i in 0..n {
                for ch in 0..3 {
                    row[3 * i + ch] = row[3 * n + ch];
                    row[3 * (width + n + i) + ch] = row[3 * (width + n - 1) + ch];
                }
            }
            for (d, &r) in row64.iter_mut().zip(&row) {
                *d = f64::from(r);
            }
            let dst = &mut out[5 * y * width..5 * (y + 1) * width];
            for x in 0..width {
                // The 2n + 1 padded pixels centred on x, three responses each.
                let win = &row64[3 * x..3 * (x + 2 * n + 1)];
                let centre = &win[3 * n..3 * n + 3];
                let mut b1 = centre[0] * g[0];
                let mut b2 = 0.0;
                let mut b3 = centre[1] * g[0];
                let mut b4 = 0.0;
                let mut b5 = centre[2] * g[0];
                let mut b6 = 0.0;
                for k in 1..=n {
                    let r = &win[3 * (n + k)..3 * (n + k) + 3];
                    let l = &win[3 * (n - k)..3 * (n - k) + 3];
                    let tg = r[0] + l[0];
                    b1 += tg * g[k];
                    b4 += tg * xxg[k];
                    b2 += (r[0] - l[0]) * xg[k];
                    b3 += (r[1] + l[1]) * g[k];
                    b6 += (r[1] - l[1]) * xg[k];
                    b5 += (r[2] + l[2]) * g[k];
                }
                let d = &mut dst[5 * x..5 * x + 5];
                d[0] = (b3 * self.ig11) as f32;
                d[1] = (b2 * self.ig11) as f32;
                d[2] = (b1 * self.ig03 + b5 * self.ig33) as f32;
                d[3] = (b1 * self.ig03 + b4 * self.ig33) as f32;
                d[4] = (b6 * self.ig55) as f32;
            }
        }
        out
    }
}

/// The per-pixel normal equations `G d = h` (as `[G11, G12, G22, h1, h2]`, with component 1
/// along `y` and 2 along `x`) of the displacement estimate (paper section 3) for the current
/// flow `d`, with the second image's coefficients sampled bilinearly at `x + d`.
fn update_matrices(r0: &[f32], r1: &[f32], d: &[f32], width: usize, height: usize) -> Vec<f32> {
    let mut m = vec![0.0f32; 5 * width * height];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let (dx, dy) = (d[2 * i], d[2 * i + 1]);
            let fx = x as f32 + dx;
            let fy = y as f32 + dy;
            let x1 = floor_i32(fx);
            let y1 = floor_i32(fy);
            let (ax, ay) = (fx - x1 as f32, fy - y1 as f32);
            let a0 = &r0[5 * i..5 * i + 5];
            let (mut r2, mut r3, mut r4, mut r5, mut r6);
            let inside =
                x1 >= 0 && y1 >= 0 && (x1 as usize) < width - 1 && (y1 as usize) < height - 1;
            if inside {
                let j = 5 * (y1 as usize * width + x1 as usize);
                let row_step = 5 * width;
                let p0 = &r1[j..j + 10];
                let p1 = &r1[j + row_step..j + row_step + 10];
                let w00 = (1.0 - ax) * (1.0 - ay);
                let w01 = ax * (1.0 - ay);
                let w10 = (1.0 - ax) * ay;
                let w11 = ax * ay;
                let s = |c: usize| w00 * p0[c] + w01 * p0[c + 5] + w10 * p1[c] + w11 * p1[c + 5];
                r2 = s(0);
                r3 = s(1);
                r4 = (a0[2] + s(2)) * 0.5;
                r5 = (a0[3] + s(3)) * 0.5;
                r6 = (a0[4] + s(4)) * 0.25;
            } else {
                r2 = 0.0;
                r3 = 0.0;
                r4 = a0[2];
                r5 = a0[3];
                r6 = a0[4] * 0.5;
            }
            r2 = (a0[0] - r2) * 0.5;
            r3 = (a0[1] - r3) * 0.5;
            r2 += r4 * dy + r6 * dx;
            r3 += r6 * dy + r5 * dx;
            let near_border = x < BORDER
                || y < BORDER
                || x >= width - BORDER.min(width)
                || y >= height - BORDER.min(height);
            if near_border {
                let weight = |p: usize, len: usize| {
                    let mut w = 1.0;
                    if p < BORDER {
                        w *= BORDER_WEIGHTS[p];
                    }
                    if p + BORDER >= len {
                        w *= BORDER_WEIGHTS[len - p - 1];
                    }
                    w
                };
                let s = weight(x, width) * weight(y, height);
                r2 *= s;
                r3 *= s;
                r4 *= s;
                r5 *= s;
                r6 *= s;
            }
            let out = &mut m[5 * i..5 * i + 5];
            out[0] = r4 * r4 + r6 * r6;
            out[1] = (r4 + r5) * r6;
            out[2] = r5 * r5 + r6 * r6;
            out[3] = r4 * r2 + r6 * r3;
            out[4] = r6 * r2 + r5 * r3;
        }
    }
    m
}

/// `floor(x)` as an integer (`f32::floor` is a libm call on baseline x86-64); coordinates here
/// are a few thousand pixels at most, far inside `i32`.
fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    if (t as f32) > x { t - 1 } else { t }
}

/// Box-averages the normal equations over a `win x win` window (replicated borders, paper
/// section 4) and solves each 2x2 system for the new interleaved flow `(u, v)`.
fn solve_blurred(m: &[f32], width: usize, height: usize, win: usize) -> Vec<f32> {
    let r = (win / 2) as isize;
    let scale = 1.0 / (win * win) as f64;
    let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
    let mut vsum = vec![0.0f64; 5 * width];
    for dy in -r..=r {
        let row = &m[5 * clamp(dy, height) * width..][..5 * width];
        for (s, &v) in vsum.iter_mut().zip(row) {
            *s += f64::from(v);
        }
    }
    let mut d = vec![0.0f32; 2 * width * height];
    for y in 0..height {
        if y > 0 {
            let add = &m[5 * clamp(y as isize + r, height) * width..][..5 * width];
            let sub = &m[5 * clamp(y as isize - r - 1, height) * width..][..5 * width];
            for ((s, &a), &b) in vsum.iter_mut().zip(add).zip(sub) {
                *s += f64::from(a) - f64::from(b);
            }
        }
        let mut acc = [0.0f64; 5];
        for dx in -r..=r {
            let x = clamp(dx, width);
            for c in 0..5 {
                acc[c] += vsum[5 * x + c];
            }
        }
        for x in 0..width {
            if x > 0 {
                let xa = clamp(x as isize + r, width);
                let xs = clamp(x as isize - r - 1, width);
                for c in 0..5 {
                    acc[c] += vsum[5 * xa + c] - vsum[5 * xs + c];
                }
            }
            let [g11, g12, g22, h1, h2] = acc.map(|a| a * scale);
            let idet = 1.0 / (g11 * g22 - g12 * g12 + DET_EPSILON);
            let o = 2 * (y * width + x);
            d[o] = ((g11 * h2 - g12 * h1) * idet) as f32;
            d[o + 1] = ((g22 * h1 - g12 * h2) * idet) as f32;
        }
    }
    d
}
