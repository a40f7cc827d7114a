//! The kernels against a direct six-loop convolution in f64: values, gradients (through the
//! adjoint identities), many bands against one, the fused activations, and which kernel each
//! test geometry reaches.

use rand::{RngExt, SeedableRng, rngs::StdRng};

use super::backward::transposed_geometry;
use super::forward::forward_by_channels;
#[cfg(target_arch = "x86_64")]
use super::geometry::STREAMED_MAX_OUT;
use super::im2col::splits_columns;
use super::*;
use crate::activation::Activation;
use crate::conv::dispatch::{ForwardKernel, forward_kernel};

/// Direct six-loop convolution in f64: the reference the banded kernels must match.
fn naive_forward(geo: &ConvGeometry, x: &[f32], w: &[f32], b: Option<&[f32]>) -> Vec<f64> {
    let [oh, ow] = geo.output().unwrap();
    let [h, wd] = geo.input;
    let [kh, kw] = geo.kernel;
    let mut out = vec![0.0f64; geo.batch * geo.c_out * oh * ow];
    for n in 0..geo.batch {
        for o in 0..geo.c_out {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = b.map_or(0.0, |b| f64::from(b[o]));
                    for c in 0..geo.c_in {
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let iy =
                                    (oy * geo.stride[0] + ky) as isize - geo.padding[0] as isize;
                                let ix =
                                    (ox * geo.stride[1] + kx) as isize - geo.padding[1] as isize;
                                let (iy, ix) = match geo.border {
                                    Border::Reflect => (mirror(iy, h), mirror(ix, wd)),
                                    Border::Zeros => (iy, ix),
                                };
                                if iy < 0 || ix < 0 || iy >= h as isize || ix >= wd as isize {
                                    continue;
                                }
                                let xv =
                                    x[((n * geo.c_in + c) * h + iy as usize) * wd + ix as usize];
                                let wv = w[((o * geo.c_in + c) * kh + ky) * kw + kx];
                                acc += f64::from(xv) * f64::from(wv);
                            }
                        }
                    }
                    out[((n * geo.c_out + o) * oh + oy) * ow + ox] = acc;
                }
            }
        }
    }
    out
}

/// Reflection of a signed index into `0..len` (written independently of `reflect`).
fn mirror(i: isize, len: usize) -> isize {
    let last = len as isize - 1;
    if i < 0 {
        -i
    } else if i > last {
        2 * last - i
    } else {
        i
    }
}

fn random(rng: &mut StdRng, len: usize) -> Vec<f32> {
    (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

fn assert_close(ours: &[f32], reference: &[f64], what: &str, geo: &ConvGeometry) {
    assert_eq!(ours.len(), reference.len(), "{what} {geo:?}");
    for (i, (a, b)) in ours.iter().zip(reference).enumerate() {
        assert!(
            (f64::from(*a) - b).abs() <= 1e-4 * b.abs().max(1.0),
            "{what} [{i}]: {a} vs {b} for {geo:?}"
        );
    }
}

fn geometries() -> Vec<ConvGeometry> {
    let g = |batch, c_in, c_out, input, kernel, stride, padding| ConvGeometry {
        batch,
        c_in,
        c_out,
        input,
        kernel,
        stride,
        padding,
        border: Border::Zeros,
    };
    let reflect = |geo: ConvGeometry| ConvGeometry {
        border: Border::Reflect,
        ..geo
    };
    vec![
        g(2, 3, 4, [9, 11], [3, 3], [1, 1], [1, 1]),
        g(1, 3, 5, [13, 17], [7, 7], [2, 2], [3, 3]), // ResNet stem
        g(3, 4, 6, [8, 10], [3, 3], [2, 2], [1, 1]),
        g(2, 5, 3, [6, 7], [1, 1], [2, 2], [0, 0]), // shortcut projection
        g(1, 8, 2, [10, 12], [5, 5], [2, 2], [2, 2]),
        g(2, 2, 3, [5, 6], [3, 3], [1, 1], [0, 0]), // reflection-padded decoder conv
        g(1, 2, 2, [4, 9], [3, 2], [1, 3], [2, 0]), // uneven kernel, stride, padding
        g(1, 2, 3, [2, 2], [3, 3], [1, 1], [1, 1]), // kernel larger than the image
        reflect(g(2, 3, 4, [5, 7], [3, 3], [1, 1], [1, 1])), // the decoder's convs
        reflect(g(1, 2, 3, [2, 2], [3, 3], [1, 1], [1, 1])), // smallest reflectable side
        reflect(g(1, 3, 2, [6, 9], [5, 5], [2, 1], [2, 3])),
        reflect(g(1, 3, 3, [7, 12], [3, 3], [2, 2], [1, 1])), // mirrored columns, split in phases
        // More than STREAMED_MAX_OUT output channels: im2col + matrix product.
        reflect(g(2, 4, 7, [6, 5], [3, 3], [1, 1], [1, 1])),
        g(1, 3, 6, [7, 8], [3, 2], [2, 1], [1, 0]),
        // Stride 1 and more than STREAMED_MAX_OUT: the input gradient as a convolution.
        g(2, 3, 5, [5, 6], [3, 3], [1, 1], [1, 1]),
        g(1, 2, 6, [5, 7], [2, 3], [1, 1], [0, 2]),
        reflect(g(1, 2, 5, [4, 6], [3, 5], [1, 1], [1, 2])),
        // 3x3 stride 1 with at least 16 inputs: Winograd (F(4x4, 3x3) forward, F(2x2, 3x3)
        // weight gradient), output sides that are and are not multiples of the tiles
        // (tiles overhanging the output), padding 0–2, both borders.
        g(2, 16, 6, [9, 11], [3, 3], [1, 1], [1, 1]),
        reflect(g(1, 16, 5, [8, 10], [3, 3], [1, 1], [1, 1])),
        g(1, 16, 5, [11, 10], [3, 3], [1, 1], [0, 0]),
        g(1, 16, 5, [7, 7], [3, 3], [1, 1], [2, 2]),
        // … and as the input gradient of a 16-output convolution.
        g(1, 5, 16, [8, 9], [3, 3], [1, 1], [1, 1]),
        // 5x5, 7x7 and 3x3 stride 2 with 8–64 outputs: the direct kernel (with AVX-512),
        // a partial channel block, partial and whole pixel blocks, both borders, strides 1
        // and 2.
        g(1, 3, 10, [13, 40], [7, 7], [2, 2], [3, 3]),
        reflect(g(2, 4, 8, [9, 70], [5, 5], [2, 1], [2, 2])),
        g(1, 2, 16, [6, 35], [5, 5], [1, 1], [2, 2]),
        g(2, 5, 12, [9, 70], [3, 3], [2, 2], [1, 1]),
        // Whole channel blocks of 8 (AVX-512) and of 6 with 4-channel tails (AVX2), a batch
        // of 2, stride 2 with a mirrored border.
        g(2, 3, 32, [11, 45], [7, 7], [2, 2], [3, 3]), // the ResNet stem's shape
        reflect(g(1, 5, 64, [9, 30], [5, 5], [2, 2], [2, 2])),
        g(1, 4, 8, [7, 20], [5, 5], [2, 2], [2, 2]),
        // An odd channel count: AVX2's 6-channel blocks (16 = 6 + 6 + 4 has no padding) pad
        // the last one.
        g(1, 3, 9, [9, 30], [5, 5], [2, 2], [2, 2]),
    ]
}

#[test]
fn the_test_geometries_reach_every_kernel() {
    let all = geometries();
    let kernel = |g: &ConvGeometry| forward_kernel(g);
    let winograd = all
        .iter()
        .filter(|g| kernel(g) == ForwardKernel::Winograd)
        .count();
    assert_eq!(winograd, 4, "forward and weight gradient through Winograd");
    let transposed = all
        .iter()
        .filter(|g| g.stride == [1, 1] && winograd::applies(&transposed_geometry(g)))
        .count();
    assert_eq!(transposed, 1, "an input gradient through Winograd");
    #[cfg(target_arch = "x86_64")]
    if direct::DirectIsa::detected().is_some() {
        let direct = |wide: bool| {
            let blocking = |g: &ConvGeometry| (g.c_out > STREAMED_MAX_OUT) == wide;
            all.iter()
                .filter(|g| kernel(g) == ForwardKernel::Direct && blocking(g))
                .count()
        };
        assert_eq!(
            direct(true),
            8,
            "forward through the direct kernel's wide blocks"
        );
        assert!(
            direct(false) >= 3,
            "forward through the direct kernel's long blocks"
        );
    }
    assert!(all.iter().any(|g| g.streams()) && all.iter().any(|g| !g.streams()));
    assert!(
        all.iter().any(|g| g.stride != [1, 1] && !g.streams()),
        "scatter path"
    );
    assert!(
        all.iter().any(|g| splits_columns(g) && !g.streams()),
        "column phases"
    );
}

#[test]
fn forward_matches_the_direct_convolution() {
    let mut rng = StdRng::seed_from_u64(7);
    for geo in geometries() {
        let x = random(&mut rng, geo.batch * geo.input_len());
        let w = random(&mut rng, geo.c_out * geo.col_rows());
        let b = random(&mut rng, geo.c_out);
        for bias in [None, Some(b.as_slice())] {
            let ours = conv2d_forward(&geo, &x, &w, &Epilogue::new(bias, Activation::Identity));
            assert_close(&ours, &naive_forward(&geo, &x, &w, bias), "forward", &geo);
        }
    }
}

/// Each instruction set's register blocks on their own: a build takes only the widest the
/// CPU has, so the AVX2 blocks would otherwise go untested on an AVX-512 machine.
#[cfg(target_arch = "x86_64")]
#[test]
fn direct_kernel_matches_the_direct_convolution_in_every_instruction_set() {
    let isas = direct::DirectIsa::available();
    if isas.is_empty() {
        eprintln!("skipped: this CPU has neither AVX-512F nor AVX2 + FMA");
        return;
    }
    let mut rng = StdRng::seed_from_u64(11);
    let mut checked = 0;
    // The wide and long blockings, both borders, strides 1 and 2, partial channel and pixel
    // blocks, ReLU after a bias.
    for geo in geometries().into_iter().filter(direct::applies) {
        let x = random(&mut rng, geo.batch * geo.input_len());
        let w = random(&mut rng, geo.c_out * geo.col_rows());
        let b = random(&mut rng, geo.c_out);
        let reference: Vec<f64> = naive_forward(&geo, &x, &w, Some(&b))
            .into_iter()
            .map(|v| v.max(0.0))
            .collect();
        let epilogue = Epilogue::new(Some(&b), Activation::Relu);
        for &isa in &isas {
            let ours = direct::forward_in(isa, &geo, &x, &w, &epilogue);
            assert_close(&ours, &reference, &format!("direct {isa:?}"), &geo);
            checked += 1;
        }
    }
    assert!(
        checked >= 8 * isas.len(),
        "{checked} direct convolutions checked"
    );
}

#[test]
fn channel_split_forward_matches_the_direct_convolution() {
    // Deep layers at a tiny resolution split output channels over the threads
    // (`splits_channels`): stride 1 and 2, zero and reflected borders, a batch of 2, and 40
    // outputs (not a multiple of the 16-channel blocks), with bias and ReLU. The channel
    // split is called directly: with AVX-512 the direct kernel takes the stride-2 case first.
    let base = ConvGeometry {
        batch: 2,
        c_in: 256,
        c_out: 40,
        input: [4, 5],
        kernel: [3, 3],
        stride: [1, 1],
        padding: [1, 1],
        border: Border::Zeros,
    };
    let cases = [
        base,
        ConvGeometry {
            border: Border::Reflect,
            ..base
        },
        ConvGeometry {
            input: [6, 9],
            stride: [2, 2],
            ..base
        },
    ];
    let mut rng = StdRng::seed_from_u64(9);
    for geo in cases {
        assert!(splits_channels(&geo), "{geo:?}");
        let x = random(&mut rng, geo.batch * geo.input_len());
        let w = random(&mut rng, geo.c_out * geo.col_rows());
        let b = random(&mut rng, geo.c_out);
        let relu = |v: f64| if v < 0.0 { 0.0 } else { v };
        let reference: Vec<f64> = naive_forward(&geo, &x, &w, Some(&b))
            .into_iter()
            .map(relu)
            .collect();
        let epilogue = Epilogue::new(Some(&b), Activation::Relu);
        let ours = forward_by_channels(&geo, &x, &w, &epilogue);
        assert_close(&ours, &reference, "channel split", &geo);
        let ours = conv2d_forward(&geo, &x, &w, &epilogue);
        assert_close(&ours, &reference, "forward", &geo);
    }
}

#[test]
fn winograd_stays_within_the_error_bound_of_a_direct_f32_sum() {
    // F(4x4, 3x3)'s transforms amplify rounding (terms scaled by up to 8), so on a long
    // channel sum (576 terms: 64 inputs, like the nets' 64-channel layers) an output that
    // cancels to near zero can miss `assert_close`'s 1e-4. The criterion held here is the
    // worst-case error of a direct f32 sum of the same terms (not a proven bound for
    // F(4x4), whose transforms add their own rounding), γ_K·Σ|w·x| with
    // γ_K = K·u / (1 − K·u) (Higham, Accuracy and Stability of Numerical Algorithms,
    // §3.1); Σ|w·x| is the direct convolution of |x| by |w|.
    let geo = ConvGeometry {
        batch: 1,
        c_in: 64,
        c_out: 20,
        input: [16, 18],
        kernel: [3, 3],
        stride: [1, 1],
        padding: [1, 1],
        border: Border::Reflect,
    };
    assert_eq!(forward_kernel(&geo), ForwardKernel::Winograd);
    let mut rng = StdRng::seed_from_u64(5);
    let x = random(&mut rng, geo.input_len());
    let w = random(&mut rng, geo.c_out * geo.col_rows());
    let reference = naive_forward(&geo, &x, &w, None);
    let abs = |v: &[f32]| v.iter().map(|v| v.abs()).collect::<Vec<f32>>();
    let magnitudes = naive_forward(&geo, &abs(&x), &abs(&w), None);
    let terms = geo.col_rows() as f64;
    let u = f64::from(f32::EPSILON) / 2.0;
    let gamma = terms * u / (1.0 - terms * u);
    let ours = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, Activation::Identity));
    for (i, ((a, b), m)) in ours.iter().zip(&reference).zip(&magnitudes).enumerate() {
        let error = (f64::from(*a) - b).abs();
        assert!(error <= gamma * m, "[{i}]: {a} vs {b}, bound {}", gamma * m);
    }
}

/// The gradients are checked through the adjoint identity: for the linear map
/// `x ↦ conv(x, w)`, `⟨g, conv(x, w)⟩ = ⟨input_grad(w, g), x⟩ = ⟨weight_grad(x, g), w⟩`,
/// and element-wise through unit probes of the direct convolution.
#[test]
fn gradients_are_the_adjoints_of_the_direct_convolution() {
    let mut rng = StdRng::seed_from_u64(11);
    for geo in geometries() {
        let x = random(&mut rng, geo.batch * geo.input_len());
        let w = random(&mut rng, geo.c_out * geo.col_rows());
        let g = random(&mut rng, geo.batch * geo.output_len());
        let dot =
            |a: &[f64], b: &[f32]| a.iter().zip(b).map(|(p, q)| p * f64::from(*q)).sum::<f64>();
        let grad_x = conv2d_input_grad(&geo, &w, &g);
        let grad_w = conv2d_weight_grad(&geo, &x, &g);
        // d⟨g, conv(x, w)⟩ / dx_i = ⟨g, conv(e_i, w)⟩.
        let mut expected_x = Vec::with_capacity(x.len());
        for i in 0..x.len() {
            let mut probe = vec![0.0f32; x.len()];
            probe[i] = 1.0;
            expected_x.push(dot(&naive_forward(&geo, &probe, &w, None), &g));
        }
        assert_close(&grad_x, &expected_x, "input gradient", &geo);
        let mut expected_w = Vec::with_capacity(w.len());
        for i in 0..w.len() {
            let mut probe = vec![0.0f32; w.len()];
            probe[i] = 1.0;
            expected_w.push(dot(&naive_forward(&geo, &x, &probe, None), &g));
        }
        assert_close(&grad_w, &expected_w, "weight gradient", &geo);
        let zeros = vec![0.0f32; geo.c_out * geo.col_rows()];
        let expected_b: Vec<f64> = (0..geo.c_out)
            .map(|o| {
                let mut probe = vec![0.0f32; geo.c_out];
                probe[o] = 1.0;
                dot(&naive_forward(&geo, &x, &zeros, Some(&probe)), &g)
            })
            .collect();
        assert_close(
            &conv2d_bias_grad(&geo, &g),
            &expected_b,
            "bias gradient",
            &geo,
        );
    }
}

#[test]
fn many_bands_give_the_same_result_as_one() {
    // Tall and wide enough that the band budget splits the image into many bands, checked
    // against the direct convolution through the adjoint identities
    // ⟨g, conv(x, w)⟩ = ⟨input_grad, x⟩ = ⟨weight_grad, w⟩, for every input-gradient path:
    // streamed forward (2 outputs), Winograd (stride 1, 16 inputs), and the two-phase
    // scatter with a zero border and with a reflected one (scattered on the padded image),
    // and a 7x7 stride-2 stem (im2col from column phases).
    let base = ConvGeometry {
        batch: 2,
        c_in: 16,
        c_out: 8,
        input: [40, 600],
        kernel: [3, 3],
        stride: [1, 1],
        padding: [1, 1],
        border: Border::Reflect,
    };
    let cases = [
        ConvGeometry { c_out: 2, ..base },
        base,
        ConvGeometry {
            stride: [2, 2],
            border: Border::Zeros,
            ..base
        },
        ConvGeometry {
            stride: [2, 2],
            padding: [2, 2],
            ..base
        },
        ConvGeometry {
            kernel: [7, 7],
            stride: [2, 2],
            padding: [3, 3],
            border: Border::Zeros,
            ..base
        },
    ];
    for geo in cases {
        let bands = geo.bands(geo.scatter_min_rows()).len();
        assert!(bands > 4, "{bands} bands for {geo:?}");
        let mut rng = StdRng::seed_from_u64(3);
        let x = random(&mut rng, geo.batch * geo.input_len());
        let w = random(&mut rng, geo.c_out * geo.col_rows());
        let reference = naive_forward(&geo, &x, &w, None);
        let ours = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, Activation::Identity));
        assert_close(&ours, &reference, "forward", &geo);
        let g = random(&mut rng, geo.batch * geo.output_len());
        let lhs: f64 = reference
            .iter()
            .zip(&g)
            .map(|(a, b)| a * f64::from(*b))
            .sum();
        let inner = |a: &[f32], b: &[f32]| -> f64 {
            a.iter()
                .zip(b)
                .map(|(p, q)| f64::from(*p) * f64::from(*q))
                .sum()
        };
        let via_x = inner(&conv2d_input_grad(&geo, &w, &g), &x);
        let via_w = inner(&conv2d_weight_grad(&geo, &x, &g), &w);
        for rhs in [via_x, via_w] {
            assert!(
                (lhs - rhs).abs() < 1e-3 * lhs.abs().max(1.0),
                "{lhs} {rhs} {geo:?}"
            );
        }
    }
}

#[test]
fn degenerate_geometries_are_reported_invalid() {
    let base = geometries()[0];
    assert!(base.is_valid());
    assert!(
        !ConvGeometry {
            stride: [0, 1],
            ..base
        }
        .is_valid()
    );
    assert!(!ConvGeometry { batch: 0, ..base }.is_valid());
    assert!(
        !ConvGeometry {
            kernel: [12, 3],
            padding: [0, 0],
            ..base
        }
        .is_valid()
    );
    let reflect = ConvGeometry {
        border: Border::Reflect,
        input: [3, 3],
        padding: [3, 3],
        ..base
    };
    assert!(
        !reflect.is_valid(),
        "reflection padding must be smaller than the side"
    );
}

#[test]
fn fused_activations_pass_nan_through() {
    let geo = geometries()[0];
    let mut x = vec![0.5f32; geo.batch * geo.input_len()];
    x[0] = f32::NAN;
    let w = vec![0.1f32; geo.c_out * geo.col_rows()];
    let activations = [
        Activation::Relu,
        Activation::Elu { alpha: 1.0 },
        Activation::Sigmoid,
    ];
    for activation in activations {
        let out = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, activation));
        assert!(out[0].is_nan(), "{activation:?} hid a NaN");
    }
}

#[test]
fn fused_activations_and_their_gradients_match_the_definitions() {
    let geo = geometries()[8];
    let mut rng = StdRng::seed_from_u64(5);
    let x = random(&mut rng, geo.batch * geo.input_len());
    let w = random(&mut rng, geo.c_out * geo.col_rows());
    let plain = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, Activation::Identity));
    for (activation, f) in [
        (Activation::Relu, (|v: f32| v.max(0.0)) as fn(f32) -> f32),
        (Activation::Elu { alpha: 0.7 }, |v: f32| {
            if v > 0.0 { v } else { 0.7 * (v.exp() - 1.0) }
        }),
        (Activation::Sigmoid, |v: f32| 1.0 / (1.0 + (-v).exp())),
    ] {
        let fused = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, activation));
        for (a, p) in fused.iter().zip(&plain) {
            assert!((a - f(*p)).abs() < 1e-6, "{activation:?}: {a} vs {}", f(*p));
        }
        // Chain rule from the output alone equals the central difference of f.
        let mut grad = vec![1.0f32; fused.len()];
        activation.backward_in_place(&fused, &mut grad);
        for ((g, p), _) in grad.iter().zip(&plain).zip(0..) {
            if p.abs() < 1e-3 {
                continue; // the kink
            }
            let h = 1e-3f64;
            let fd = (f64::from(f((*p as f64 + h) as f32)) - f64::from(f((*p as f64 - h) as f32)))
                / (2.0 * h);
            assert!(
                (f64::from(*g) - fd).abs() < 1e-2,
                "{activation:?} at {p}: {g} vs {fd}"
            );
        }
    }
}
