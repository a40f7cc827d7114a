//! Turning sequences into training batches: one sample is decoded, resized, optionally flipped,
//! given its Farneback flows and colour-jittered network-input copies ([`load_sample`]); a
//! [`Loader`] assembles batches of plain arrays on worker threads behind a bounded prefetch
//! queue, in an order fixed by the seed and the epoch.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, bounded};
use image::RgbImage;
use monoscale_geom::{Intrinsics, Pose, mirrored_horizontally};
use rand::{RngExt, SeedableRng, rngs::StdRng};

use crate::DataError;
use crate::augment::{AugmentDraw, AugmentParams};
use crate::flow::{FarnebackParams, Flow, farneback};
use crate::image_buf::{ImageF32, gray_from_rgb8};
use crate::sample::{PairIndex, SampleIndex, Sequence};

/// Which flows a sample carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FlowMode {
    /// No flow.
    None,
    /// Target to each source (the forward-pose input).
    #[default]
    Forward,
    /// Forward and source to target (for the inverse pose as well).
    ForwardAndInverse,
}

/// One loaded training sample. Images are planar RGB `f32` in [0, 1] at the training resolution.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Position of the sequence in the loader's list.
    pub sequence: usize,
    /// The target frame's dataset index.
    pub target_index: usize,
    /// The target frame (for the losses).
    pub target: ImageF32,
    /// The sources, previous then next (for the losses).
    pub sources: [ImageF32; 2],
    /// The target as the networks see it (colour-jittered copy, or equal to `target`).
    pub target_input: ImageF32,
    /// The sources as the networks see them.
    pub source_inputs: [ImageF32; 2],
    /// Flow target -> previous and target -> next, pixels.
    pub flows: Option<[Flow; 2]>,
    /// Flow previous -> target and next -> target, pixels.
    pub inverse_flows: Option<[Flow; 2]>,
    /// Intrinsics at the training resolution, flipped with the images when `flipped`.
    pub intrinsics: Intrinsics,
    /// Known camera height, metres.
    pub camera_height_m: f64,
    /// Whether the sample was mirrored.
    pub flipped: bool,
    /// Ground-truth `T_source_target` for the previous and the next source, from the frames'
    /// poses (mirrored with the images when `flipped`); `None` when a frame has no pose.
    pub motions_gt: Option<[Pose; 2]>,
    /// The target seen by the stereo partner camera, when asked for and the data has it.
    pub stereo: Option<StereoView>,
}

/// A target frame as the rectified stereo partner camera saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoView {
    /// The partner's image, planar RGB in [0, 1], flipped with the sample.
    pub image: ImageF32,
    /// The partner's position along the target camera's +x axis, metres. Mirroring a sample
    /// puts the partner on the other side, so a flipped sample has the offset negated.
    pub offset_m: f64,
}

/// Loads sample `index` of `seq` with augmentation `draw`: frames are flipped first, flows are
/// computed on the (flipped) un-jittered frames, and jitter touches only the input copies.
/// `stereo` also loads the target's stereo partner image, where the data has one.
pub fn load_sample(
    seq: &Sequence,
    sequence: usize,
    index: SampleIndex,
    draw: &AugmentDraw,
    flow_mode: FlowMode,
    flow: &FarnebackParams,
    stereo: bool,
) -> Result<Sample, DataError> {
    let orient = |img: RgbImage| {
        if draw.flip {
            image::imageops::flip_horizontal(&img)
        } else {
            img
        }
    };
    let load = |p: usize| -> Result<RgbImage, DataError> { Ok(orient(seq.load_frame(p)?)) };
    let target = load(index.target)?;
    let sources = [load(index.previous)?, load(index.next)?];
    let stereo = match (stereo, seq.stereo_offset_m) {
        (true, Some(offset_m)) => seq.load_stereo_frame(index.target)?.map(|img| StereoView {
            image: ImageF32::from_rgb8(&orient(img)),
            offset_m: if draw.flip { -offset_m } else { offset_m },
        }),
        _ => None,
    };
    let (w, h) = (target.width() as usize, target.height() as usize);
    let (flows, inverse_flows) = match flow_mode {
        FlowMode::None => (None, None),
        FlowMode::Forward | FlowMode::ForwardAndInverse => {
            let gt = gray_from_rgb8(&target);
            let gs = [gray_from_rgb8(&sources[0]), gray_from_rgb8(&sources[1])];
            let fwd = [
                farneback(&gt, &gs[0], w, h, flow)?,
                farneback(&gt, &gs[1], w, h, flow)?,
            ];
            let inv = if flow_mode == FlowMode::ForwardAndInverse {
                Some([
                    farneback(&gs[0], &gt, w, h, flow)?,
                    farneback(&gs[1], &gt, w, h, flow)?,
                ])
            } else {
                None
            };
            (Some(fwd), inv)
        }
    };
    let target = ImageF32::from_rgb8(&target);
    let sources = [
        ImageF32::from_rgb8(&sources[0]),
        ImageF32::from_rgb8(&sources[1]),
    ];
    let jitter = |img: &ImageF32| draw.jitter.map_or_else(|| img.clone(), |j| j.apply(img));
    let intrinsics = if draw.flip {
        seq.intrinsics.flipped_horizontally(seq.resolution.width)
    } else {
        seq.intrinsics
    };
    Ok(Sample {
        sequence,
        target_index: seq.frames[index.target].index,
        target_input: jitter(&target),
        source_inputs: [jitter(&sources[0]), jitter(&sources[1])],
        target,
        sources,
        flows,
        inverse_flows,
        intrinsics,
        camera_height_m: seq.camera_height_m,
        flipped: draw.flip,
        motions_gt: motions_from_poses(seq, index, draw.flip),
        stereo,
    })
}

/// `T_source_target = T_world_source⁻¹ · T_world_target` for the previous and the next source
/// of `index`, mirrored when the sample is flipped; `None` unless all three frames have poses.
fn motions_from_poses(seq: &Sequence, index: SampleIndex, flip: bool) -> Option<[Pose; 2]> {
    let pose = |p: usize| seq.frames[p].t_world_cam;
    let target = pose(index.target)?;
    let motion = |p: usize| pose(p).map(|source| source.inverse() * target);
    let motions = [motion(index.previous)?, motion(index.next)?];
    Some(if flip {
        motions.map(|m| mirrored_horizontally(&m))
    } else {
        motions
    })
}

/// Two consecutive frames for evaluation, with the flow from the first to the second.
#[derive(Debug, Clone)]
pub struct PairSample {
    /// The earlier frame, planar RGB in [0, 1].
    pub first: ImageF32,
    /// The later frame.
    pub second: ImageF32,
    /// Flow first -> second, pixels, when asked for.
    pub flow: Option<Flow>,
    /// Intrinsics at the training resolution.
    pub intrinsics: Intrinsics,
}

/// Loads evaluation pair `index` of `seq` (no augmentation).
pub fn load_pair(
    seq: &Sequence,
    index: PairIndex,
    flow: Option<&FarnebackParams>,
) -> Result<PairSample, DataError> {
    let a = seq.load_frame(index.first)?;
    let b = seq.load_frame(index.second)?;
    let flow = match flow {
        Some(p) => Some(farneback(
            &gray_from_rgb8(&a),
            &gray_from_rgb8(&b),
            a.width() as usize,
            a.height() as usize,
            p,
        )?),
        None => None,
    };
    Ok(PairSample {
        first: ImageF32::from_rgb8(&a),
        second: ImageF32::from_rgb8(&b),
        flow,
        intrinsics: seq.intrinsics,
    })
}

/// A batch of samples as plain arrays, ready to become tensors.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Samples in the batch (may be fewer than the batch size at the end of an epoch or when
    /// bad samples were skipped).
    pub len: usize,
    /// Image height.
    pub height: usize,
    /// Image width.
    pub width: usize,
    /// Targets for the losses, `[len, 3, H, W]`.
    pub targets: Vec<f32>,
    /// Previous and next sources for the losses, each `[len, 3, H, W]`.
    pub sources: [Vec<f32>; 2],
    /// Network-input targets (jittered), `[len, 3, H, W]`.
    pub target_inputs: Vec<f32>,
    /// Network-input sources, each `[len, 3, H, W]`.
    pub source_inputs: [Vec<f32>; 2],
    /// Flows target -> previous / next, each `[len, 2, H, W]` (u plane then v plane); empty
    /// without flow.
    pub flows: [Vec<f32>; 2],
    /// Flows previous / next -> target, each `[len, 2, H, W]`; empty unless asked for.
    pub inverse_flows: [Vec<f32>; 2],
    /// Intrinsics per sample (flipped ones for flipped samples).
    pub intrinsics: Vec<Intrinsics>,
    /// Camera height per sample, metres.
    pub camera_height_m: Vec<f64>,
    /// `(sequence position, target frame index)` per sample.
    pub ids: Vec<(usize, usize)>,
    /// Whether each sample was flipped.
    pub flipped: Vec<bool>,
    /// Ground-truth `T_source_target` (previous, next) per sample, where the data has poses.
    pub motions_gt: Vec<Option<[Pose; 2]>>,
    /// The target's stereo partner view per sample, where asked for and present.
    pub stereo: Vec<Option<StereoView>>,
    /// Samples skipped in this batch (`skip_bad_frames`), with the reason.
    pub skipped: Vec<String>,
}

impl Batch {
    fn push(&mut self, s: Sample) {
        self.height = s.target.height;
        self.width = s.target.width;
        self.len += 1;
        self.targets.extend_from_slice(&s.target.data);
        self.target_inputs.extend_from_slice(&s.target_input.data);
        for k in 0..2 {
            self.sources[k].extend_from_slice(&s.sources[k].data);
            self.source_inputs[k].extend_from_slice(&s.source_inputs[k].data);
            if let Some(f) = &s.flows {
                self.flows[k].extend_from_slice(&f[k].u);
                self.flows[k].extend_from_slice(&f[k].v);
            }
            if let Some(f) = &s.inverse_flows {
                self.inverse_flows[k].extend_from_slice(&f[k].u);
                self.inverse_flows[k].extend_from_slice(&f[k].v);
            }
        }
        self.intrinsics.push(s.intrinsics);
        self.camera_height_m.push(s.camera_height_m);
        self.ids.push((s.sequence, s.target_index));
        self.flipped.push(s.flipped);
        self.motions_gt.push(s.motions_gt);
        self.stereo.push(s.stereo);
    }
}

/// Loader settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoaderConfig {
    /// Samples per batch (the reference trains with 6).
    pub batch_size: usize,
    /// Worker threads.
    pub workers: usize,
    /// Finished batches that may wait in the queue.
    pub prefetch_batches: usize,
    /// Seed for the order and the augmentation.
    pub seed: u64,
    /// Shuffle the samples each epoch (otherwise sequence order).
    pub shuffle: bool,
    /// Augmentation.
    pub augment: AugmentParams,
    /// Which flows to compute.
    pub flow_mode: FlowMode,
    /// Flow parameters.
    pub flow: FarnebackParams,
    /// Skip samples whose frames fail to load (with a warning) instead of failing the batch.
    pub skip_bad_frames: bool,
    /// Also load each target's stereo partner image (stereo supervision).
    pub stereo: bool,
    /// Sources up to this many frames from the target: an epoch holds every sample of every
    /// stride from 1 to this ([`Sequence::samples_with_stride`]); 1 is consecutive frames
    /// only.
    pub max_frame_stride: usize,
}

impl Default for LoaderConfig {
    fn default() -> Self {
        Self {
            batch_size: 6,
            workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            prefetch_batches: 4,
            seed: 0,
            shuffle: true,
            augment: AugmentParams::default(),
            flow_mode: FlowMode::Forward,
            flow: FarnebackParams::default(),
            skip_bad_frames: false,
            stereo: false,
            max_frame_stride: 1,
        }
    }
}

/// Mixes seed parts into one 64-bit seed (SplitMix64 finaliser).
fn mix(parts: &[u64]) -> u64 {
    parts.iter().fold(0x9E37_79B9_7F4A_7C15, |acc, &p| {
        let mut z = acc ^ p.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    })
}

/// Batches from a set of sequences on worker threads.
#[derive(Debug, Clone)]
pub struct Loader {
    sequences: Arc<[Sequence]>,
    items: Arc<[(usize, SampleIndex)]>,
    config: LoaderConfig,
}

impl Loader {
    /// A loader over every sample of `sequences`.
    pub fn new(sequences: Vec<Sequence>, config: LoaderConfig) -> Result<Self, DataError> {
        if config.batch_size == 0
            || config.workers == 0
            || config.prefetch_batches == 0
            || config.max_frame_stride == 0
        {
            return Err(DataError::Invalid {
                what: "loader config",
                message: format!(
                    "batch_size, workers, prefetch_batches and max_frame_stride must be \
                     positive, got {}, {}, {}, {}",
                    config.batch_size,
                    config.workers,
                    config.prefetch_batches,
                    config.max_frame_stride
                ),
            });
        }
        let items: Vec<(usize, SampleIndex)> = (1..=config.max_frame_stride)
            .flat_map(|stride| {
                sequences.iter().enumerate().flat_map(move |(i, s)| {
                    s.samples_with_stride(stride)
                        .into_iter()
                        .map(move |x| (i, x))
                })
            })
            .collect();
        Ok(Self {
            sequences: sequences.into(),
            items: items.into(),
            config,
        })
    }

    /// Samples per epoch.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The sequences, in loader order.
    pub fn sequences(&self) -> &[Sequence] {
        &self.sequences
    }

    /// The sample order of `epoch`: a seeded shuffle (or sequence order).
    pub fn epoch_order(&self, epoch: u64) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.items.len()).collect();
        if self.config.shuffle {
            let mut rng = StdRng::seed_from_u64(mix(&[self.config.seed, epoch]));
            for i in (1..order.len()).rev() {
                order.swap(i, rng.random_range(0..=i));
            }
        }
        order
    }

    /// Loads one sample of `epoch` (its augmentation depends only on seed, epoch and sample).
    pub fn load(&self, epoch: u64, item: usize) -> Result<Sample, DataError> {
        let (seq_pos, index) = self.items[item];
        let seq = &self.sequences[seq_pos];
        // The stride joins the seed only beyond 1, so consecutive-frame samples draw what
        // they drew before strides existed (recorded runs replay).
        let stride = (index.target - index.previous) as u64;
        let parts = [
            self.config.seed,
            epoch,
            seq_pos as u64,
            seq.frames[index.target].index as u64,
            stride,
        ];
        let draw = self
            .config
            .augment
            .draw(mix(if stride > 1 { &parts } else { &parts[..4] }));
        load_sample(
            seq,
            seq_pos,
            index,
            &draw,
            self.config.flow_mode,
            &self.config.flow,
            self.config.stereo,
        )
    }

    /// Starts the workers for `epoch`; the iterator yields the batches in order.
    pub fn epoch(&self, epoch: u64) -> EpochIter {
        self.epoch_from(epoch, 0)
    }

    /// The number of batches in one epoch.
    pub fn batches_per_epoch(&self) -> usize {
        self.items.len().div_ceil(self.config.batch_size)
    }

    /// Like [`Loader::epoch`], but starting at batch `first_batch` (counted from 0): a resumed
    /// training run continues with exactly the batches an uninterrupted one would have seen,
    /// since the order and each sample's augmentation depend only on seed, epoch and sample.
    pub fn epoch_from(&self, epoch: u64, first_batch: usize) -> EpochIter {
        let order: Arc<[usize]> = self.epoch_order(epoch).into();
        let batches = order.len().div_ceil(self.config.batch_size);
        let first_batch = first_batch.min(batches);
        let next = Arc::new(AtomicUsize::new(first_batch));
        let (tx, rx) = bounded(self.config.prefetch_batches);
        let workers = (0..self.config.workers.min((batches - first_batch).max(1)))
            .map(|_| {
                let (loader, order, next, tx) =
                    (self.clone(), order.clone(), next.clone(), tx.clone());
                std::thread::spawn(move || {
                    loop {
                        let b = next.fetch_add(1, Ordering::Relaxed);
                        if b >= batches {
                            break;
                        }
                        let bs = loader.config.batch_size;
                        let items = &order[b * bs..((b + 1) * bs).min(order.len())];
                        if tx.send((b, loader.build_batch(epoch, items))).is_err() {
                            break; // the consumer has gone
                        }
                    }
                })
            })
            .collect();
        EpochIter {
            rx: Some(rx),
            workers,
            pending: BTreeMap::new(),
            next_batch: first_batch,
            batches,
        }
    }

    fn build_batch(&self, epoch: u64, items: &[usize]) -> Result<Batch, DataError> {
        let mut batch = Batch::default();
        for &item in items {
            match self.load(epoch, item) {
                Ok(s) => batch.push(s),
                Err(e) if self.config.skip_bad_frames => {
                    log::warn!("skipping sample: {e}");
                    batch.skipped.push(e.to_string());
                }
                Err(e) => return Err(e),
            }
        }
        Ok(batch)
    }
}

/// The batches of one epoch, in order; dropping it stops the workers.
pub struct EpochIter {
    rx: Option<Receiver<(usize, Result<Batch, DataError>)>>,
    workers: Vec<JoinHandle<()>>,
    pending: BTreeMap<usize, Result<Batch, DataError>>,
    next_batch: usize,
    batches: usize,
}

impl Iterator for EpochIter {
    type Item = Result<Batch, DataError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next_batch >= self.batches {
            return None;
        }
        let rx = self.rx.as_ref()?;
        while !self.pending.contains_key(&self.next_batch) {
            let (b, batch) = rx.recv().ok()?;
            self.pending.insert(b, batch);
        }
        let out = self.pending.remove(&self.next_batch);
        self.next_batch += 1;
        out
    }
}

impl Drop for EpochIter {
    fn drop(&mut self) {
        self.rx = None; // unblocks workers waiting to send
        for w in self.workers.drain(..) {
            if w.join().is_err() {
                log::error!("a loader worker panicked");
            }
        }
    }
}
