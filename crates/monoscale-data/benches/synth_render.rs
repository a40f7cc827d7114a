//! Render speed of the synthetic world at 192x640 (the goal: at least 20 frames/s on 2 cores).
//! Frames are rendered in memory on one thread (the reference) and on all cores, then a small
//! dataset is written end to end (render + PNG encoding + atomic writes).
//!
//! The machine is shared, so wall-clock frames/s depend on what else runs. Each run therefore
//! also reports frames per CPU-second of this process (from `/proc/self/stat`) and the load
//! average: frames per CPU-second times the cores is the rate on an otherwise idle machine.
//!
//! `cargo bench -p monoscale-data --bench synth_render`

use std::time::Instant;

use monoscale_data::synth::{DatasetOptions, World, WorldConfig, write_dataset};

const FRAMES: usize = 60;
const SEEDS: [u64; 2] = [1, 2];
const GOAL_FPS: f64 = 20.0;

/// CPU time (user + system) this process has used, seconds; `None` off Linux.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which ends with the last ')'): utime and stime are the
    // 12th and 13th, in clock ticks of 1/100 s (Linux's USER_HZ).
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// The first field of `/proc/loadavg` (runnable threads averaged over a minute).
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

/// Wall-clock frames/s and frames per CPU-second rendering every frame of one world per seed,
/// on the current rayon pool.
fn render_fps(config: &WorldConfig) -> (f64, Option<f64>) {
    let worlds: Vec<World> = SEEDS
        .iter()
        .map(|&s| World::new(config, s).expect("world"))
        .collect();
    // Warm-up: one frame per world (texture tables, page faults).
    for world in &worlds {
        world.render_frame(0).expect("render");
    }
    let t0 = Instant::now();
    let c0 = cpu_seconds();
    let mut checksum = 0.0_f64;
    for world in &worlds {
        for i in 0..world.frame_count() {
            let frame = world.render_frame(i).expect("render");
            checksum += f64::from(frame.depth_m[frame.depth_m.len() / 2]);
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    let cpu = c0.zip(cpu_seconds()).map(|(a, b)| b - a);
    assert!(checksum.is_finite());
    let frames = (worlds.len() * config.frames) as f64;
    (frames / secs.max(1e-9), cpu.map(|c| frames / c.max(1e-2)))
}

fn per_cpu(value: Option<f64>) -> String {
    value.map_or_else(|| "?".into(), |v| format!("{v:.1}"))
}

fn main() {
    let config = WorldConfig {
        frames: FRAMES,
        ..WorldConfig::default()
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool")
        .install(|| render_fps(&config));
    let (single, single_cpu) = single;
    println!(
        "synth render {}x{}, 1 thread: {single:.1} frames/s, {} frames per CPU-second (reference; load average {})",
        config.width,
        config.height,
        per_cpu(single_cpu),
        load_average()
    );
    let (all, all_cpu) = render_fps(&config);
    println!(
        "synth render {}x{}, {cores} threads: {all:.1} frames/s = {:.2}x the 1-thread reference, {:.2}x the {GOAL_FPS} frames/s goal; {} frames per CPU-second (load average {})",
        config.width,
        config.height,
        all / single,
        all / GOAL_FPS,
        per_cpu(all_cpu),
        load_average()
    );
    if let Some(per_cpu) = all_cpu {
        let idle = per_cpu * cores as f64;
        println!(
            "synth render {}x{}, idle {cores}-core estimate: {idle:.1} frames/s = {:.2}x the {GOAL_FPS} frames/s goal",
            config.width,
            config.height,
            idle / GOAL_FPS
        );
    }

    let dir = tempfile::tempdir().expect("temp dir");
    let options = DatasetOptions {
        out_dir: dir.path().join("synth"),
        world: WorldConfig {
            frames: FRAMES / 2,
            ..config.clone()
        },
        sequences: 2,
        seed: 0,
        force: false,
    };
    let t0 = Instant::now();
    write_dataset(&options, &|| {}).expect("write dataset");
    let written = (options.sequences * options.world.frames) as f64 / t0.elapsed().as_secs_f64();
    println!(
        "synth write_dataset {}x{} (render + PNG + atomic writes): {written:.1} frames/s = {:.2}x the in-memory render",
        config.width,
        config.height,
        written / all
    );
}
