//! The forward convolution: its input (plain, or upsampled with a skip read row by row), the
//! entries [`conv2d_forward`] and [`conv2d_forward_upsampled`], the banded im2col + gemm
//! forward, the streamed forward of few-output layers, and the channel-split forward of deep
//! low-resolution layers. Which of these (or the direct and Winograd kernels) runs a layer is
//! decided in `conv::dispatch`.

use rayon::prelude::*;

use crate::scratch::Scratch;
use crate::upsample::kernels::{UpsampleShape, duplicate, duplicate_add, upsample_forward};
use crate::zeros::zeros;

use super::super::dispatch::{ForwardKernel, forward_kernel};
#[cfg(target_arch = "x86_64")]
use super::direct;
use super::epilogue::Epilogue;
use super::gemm::{Mat, SharedMut, matmul};
use super::geometry::{ConvGeometry, check_lengths, for_each_band_chunk};
use super::im2col::{for_each_gathered_row, im2col};
use super::winograd;

/// A forward convolution's input batch as the kernels read it.
#[derive(Debug, Clone, Copy)]
pub enum ConvInput<'a> {
    /// `[B, C_in, H, W]` values.
    Plain(&'a [f32]),
    /// The nearest 2x upsampling of `low` (`[B, C_in, H/2, W/2]`) plus `skip`
    /// (`[B, C_in, H, W]`) when given: the decoder's input, computed row by row as the
    /// kernel reads it instead of written out first.
    Upsampled {
        /// The half-resolution feature map.
        low: &'a [f32],
        /// Added to the upsampled map.
        skip: Option<&'a [f32]>,
    },
}

impl<'a> ConvInput<'a> {
    /// Image `index` of the batch.
    #[inline]
    pub(super) fn image(self, geo: &ConvGeometry, index: usize) -> ImageRows<'a> {
        let len = geo.input_len();
        match self {
            Self::Plain(x) => ImageRows::Plain(&x[index * len..][..len]),
            Self::Upsampled { low, skip } => ImageRows::Upsampled {
                low: &low[index * len / 4..][..len / 4],
                skip: skip.map(|skip| &skip[index * len..][..len]),
            },
        }
    }

    /// Values it holds: the plain input's or the half-resolution map's (plus the skip's).
    #[inline]
    pub(super) fn check(self, geo: &ConvGeometry) {
        let len = geo.batch * geo.input_len();
        match self {
            Self::Plain(x) => check_lengths(geo, x.len(), len, "input"),
            Self::Upsampled { low, skip } => {
                let [h, w] = geo.input;
                assert!(
                    h % 2 == 0 && w % 2 == 0,
                    "upsampled input of odd size {h}x{w}"
                );
                check_lengths(geo, low.len(), len / 4, "half-resolution input");
                if let Some(skip) = skip {
                    check_lengths(geo, skip.len(), len, "skip");
                }
            }
        }
    }
}

/// One image of a [`ConvInput`].
#[derive(Debug, Clone, Copy)]
pub(super) enum ImageRows<'a> {
    /// `[C_in, H, W]`.
    Plain(&'a [f32]),
    /// `[C_in, H/2, W/2]` upsampled, plus `[C_in, H, W]`.
    Upsampled {
        low: &'a [f32],
        skip: Option<&'a [f32]>,
    },
}

impl ImageRows<'_> {
    /// The first `dst.len()` columns of input row `iy` of channel `channel`.
    #[inline]
    pub(super) fn write_row(&self, geo: &ConvGeometry, channel: usize, iy: usize, dst: &mut [f32]) {
        let [h, w] = geo.input;
        match *self {
            Self::Plain(image) => {
                dst.copy_from_slice(&image[(channel * h + iy) * w..][..dst.len()]);
            }
            Self::Upsampled { low, skip } => {
                // Whole rows only: the kernels' padded rows always hold the full width.
                debug_assert_eq!(dst.len(), w, "an upsampled row is read whole");
                let low_w = w / 2;
                let src = &low[(channel * h / 2 + iy / 2) * low_w..][..low_w];
                match skip {
                    Some(skip) => duplicate_add(src, &skip[(channel * h + iy) * w..][..w], dst),
                    None => duplicate(src, dst),
                }
            }
        }
    }
}

/// [`conv2d_forward`] of the nearest 2x upsampling of `low` plus `skip` (shapes as
/// [`ConvInput::Upsampled`]; `geo.input` is the upsampled size): the layers that Winograd
/// takes read the upsampled rows as they transform them, the others get the upsampled map
/// written out first.
pub fn conv2d_forward_upsampled(
    geo: &ConvGeometry,
    low: &[f32],
    skip: Option<&[f32]>,
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    let input = ConvInput::Upsampled { low, skip };
    check_operands(geo, input, weight, epilogue);
    if forward_kernel(geo) == ForwardKernel::Winograd {
        return winograd::forward(geo, input, weight, epilogue);
    }
    let [h, w] = geo.input;
    let shape = UpsampleShape {
        planes: geo.batch * geo.c_in,
        input: [h / 2, w / 2],
    };
    let x = upsample_forward(shape, low, skip);
    conv2d_forward(geo, &x, weight, epilogue)
}

/// Panics (naming the operand) unless the input, weight and epilogue slices have the sizes
/// `geo` gives them.
pub(super) fn check_operands(
    geo: &ConvGeometry,
    input: ConvInput,
    weight: &[f32],
    epilogue: &Epilogue,
) {
    input.check(geo);
    check_lengths(geo, weight.len(), geo.c_out * geo.col_rows(), "weight");
    epilogue.check(geo);
}

/// Forward convolution: `out[n, o] = epilogue(Σ_{c,ky,kx} w[o, c, ky, kx] · x[n, c, ·, ·])`
/// ([`Epilogue`]: scale, bias, residual, activation).
///
/// `x` is `[B, C_in, H, W]`, `weight` `[C_out, C_in, k_h, k_w]`;
/// returns `[B, C_out, H_out, W_out]`. The geometry must be valid and the slices sized to it.
pub fn conv2d_forward(
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    check_operands(geo, ConvInput::Plain(x), weight, epilogue);
    match forward_kernel(geo) {
        #[cfg(target_arch = "x86_64")]
        ForwardKernel::Direct => direct::forward(geo, x, weight, epilogue),
        ForwardKernel::Winograd => winograd::forward(geo, ConvInput::Plain(x), weight, epilogue),
        ForwardKernel::ChannelSplit => forward_by_channels(geo, x, weight, epilogue),
        ForwardKernel::Banded => forward_banded(geo, x, weight, epilogue),
    }
}

/// [`conv2d_forward`] in bands of output rows ([`ConvGeometry::forward_bands`]): per band
/// im2col + one matrix product, or for a few output channels the streamed loop
/// ([`ConvGeometry::streams`]), then the epilogue while the band is in cache.
fn forward_banded(geo: &ConvGeometry, x: &[f32], weight: &[f32], epilogue: &Epilogue) -> Vec<f32> {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let plane = out_h * out_w;
    let mut out = zeros(geo.batch * geo.output_len());
    let out_ptr = SharedMut(out.as_mut_ptr());
    let k = geo.col_rows();
    for_each_band_chunk(geo.forward_bands(), |bands| {
        let mut col = Scratch::take();
        for band in bands {
            let n = band.rows.len() * out_w;
            let image = &x[band.image * geo.input_len()..][..geo.input_len()];
            let band_start = geo.band_start(band);
            if !geo.streams() {
                let col = col.slice(k * n);
                im2col(geo, image, band.rows.clone(), col);
                // SAFETY: the band's output rows of image `band.image` (in every channel) are
                // written by this band only, and the `C_out × n` block at row stride `plane`
                // stays inside `out`; `col` is this thread's own buffer.
                unsafe {
                    matmul(
                        Mat::new(out_ptr.get().add(band_start), plane, 1),
                        false,
                        [geo.c_out, n, k],
                        Mat::new(weight.as_ptr().cast_mut(), k, 1),
                        Mat::new(col.as_ptr().cast_mut(), n, 1),
                    );
                }
            }
            // SAFETY: as above; the per-channel slices are disjoint.
            let mut channels: Vec<&mut [f32]> = (0..geo.c_out)
                .map(|channel| unsafe {
                    std::slice::from_raw_parts_mut(
                        out_ptr.get().add(band_start + channel * plane),
                        n,
                    )
                })
                .collect();
            if geo.streams() {
                forward_band_streamed(geo, image, weight, band.rows.clone(), &mut channels);
            }
            for (channel, values) in channels.iter_mut().enumerate() {
                epilogue.apply(values, channel, band_start + channel * plane);
            }
        }
    });
    out
}

/// Largest whole-image im2col matrix (`f32`s, 4 MiB) for which [`forward_by_channels`] runs.
pub(super) const WHOLE_IMAGE_BUDGET: usize = 1024 * 1024;

/// Output columns of a band's product below which bands stop paying: each band's product
/// re-packs the whole weight for a sliver of output.
pub(super) const MIN_BAND_COLUMNS: usize = 32;

/// True when the forward splits output channels over the threads instead of output rows:
/// layers with so few output rows that their forward bands
/// ([`ConvGeometry::forward_bands`]) would multiply the weight by fewer than
/// [`MIN_BAND_COLUMNS`] columns (the egomotion net's last layers, 3x10 and 2x5 for a 192x640
/// input), and whose whole im2col matrix is small (docs/performance.md, "Kernel thresholds").
pub(in crate::conv) fn splits_channels(geo: &ConvGeometry) -> bool {
    let [_, out_w] = geo.output().unwrap_or([0, 0]);
    let whole = geo.col_rows() * geo.output_len() / geo.c_out.max(1);
    let band_rows = geo
        .forward_bands()
        .first()
        .map_or(0, |band| band.rows.len());
    !geo.streams() && band_rows * out_w < MIN_BAND_COLUMNS && whole <= WHOLE_IMAGE_BUDGET
}

/// [`conv2d_forward`] for [`splits_channels`] layers: per image, the whole im2col matrix
/// once, then one product per block of output channels on each thread (the weight split
/// between the threads instead of re-read by every band), with the epilogue.
pub(super) fn forward_by_channels(
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let (plane, k) = (out_h * out_w, geo.col_rows());
    let mut out = zeros(geo.batch * geo.output_len());
    let mut col = zeros(k * plane);
    // Blocks of output channels, a multiple of gemm's 16-row kernel, one or two per thread.
    let threads = rayon::current_num_threads().max(1);
    let block = geo
        .c_out
        .div_ceil(threads)
        .next_multiple_of(16)
        .min(geo.c_out)
        .max(1);
    for (image, out) in out.chunks_exact_mut(geo.output_len()).enumerate() {
        let image_start = image * geo.output_len();
        let image = &x[image * geo.input_len()..][..geo.input_len()];
        im2col(geo, image, 0..out_h, &mut col);
        out.par_chunks_mut(block * plane)
            .enumerate()
            .for_each(|(index, out)| {
                let (first, channels) = (index * block, out.len() / plane);
                // SAFETY: `out` holds `channels × plane` values, the weight rows
                // `first .. first + channels` hold `channels × k`, `col` holds `k × plane`;
                // `out` is this task's own.
                unsafe {
                    matmul(
                        Mat::new(out.as_mut_ptr(), plane, 1),
                        false,
                        [channels, plane, k],
                        Mat::new(weight[first * k..].as_ptr().cast_mut(), k, 1),
                        Mat::new(col.as_ptr().cast_mut(), plane, 1),
                    );
                }
                for (channel, values) in out.chunks_exact_mut(plane).enumerate() {
                    let channel = first + channel;
                    epilogue.apply(values, channel, image_start + channel * plane);
                }
            });
    }
    out
}

simd_kernel! {
    /// Forward of one band for a few output channels: each gathered im2col row is added, times
    /// its weight, into every output channel. `out[o]` is channel `o`'s band.
    pub(super) fn forward_band_streamed(
        geo: &ConvGeometry,
        image: &[f32],
        weight: &[f32],
        rows: std::ops::Range<usize>,
        out: &mut [&mut [f32]],
    ) {
        let [_, out_w] = geo.output().expect("valid geometry");
        let k = geo.col_rows();
        for_each_gathered_row(geo, image, rows, |i, row, gathered| {
            for (channel, out) in out.iter_mut().enumerate() {
                let w = weight[channel * k + row];
                let out = &mut out[i * out_w..][..out_w];
                out.iter_mut().zip(gathered).for_each(|(o, g)| *o += w * g);
            }
        });
    }
}
