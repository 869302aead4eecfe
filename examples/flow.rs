//! Dense optical flow between two images with the project's DIS flow.
//!
//! `flow A.png B.png OUT.flo [--repeat N] [--set NAME=VALUE]...`
//!
//! Writes the Middlebury `.flo` file and a colour-coded PNG beside it
//! (`OUT.png`) and prints the median computation time over `N` runs
//! (default 10; loading and conversion to grey are not timed), wall clock
//! and this thread's CPU time (the latter is what a loaded machine cannot
//! inflate), single thread.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use fitmirror::imaging::flow::io::{flow_to_color, write_flo};
use fitmirror::imaging::flow::{DisFlow, FlowParams, GrayView};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut pos = Vec::new();
    let mut repeat = 10usize;
    let mut params = FlowParams::default();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--repeat" => repeat = it.next().context("--repeat N")?.parse()?,
            "--set" => {
                let kv = it.next().context("--set NAME=VALUE")?;
                let (k, v) = kv.split_once('=').context("--set NAME=VALUE")?;
                match k {
                    "finest_level" => params.finest_level = v.parse()?,
                    "patch_stride" => params.patch_stride = v.parse()?,
                    "iterations" => params.iterations = v.parse()?,
                    "outer" => params.variational.outer = v.parse()?,
                    "inner" => params.variational.inner = v.parse()?,
                    "alpha" => params.variational.alpha = v.parse()?,
                    "delta" => params.variational.delta = v.parse()?,
                    "gamma" => params.variational.gamma = v.parse()?,
                    "omega" => params.variational.omega = v.parse()?,
                    "epsilon" => params.variational.epsilon = v.parse()?,
                    "zeta" => params.variational.zeta = v.parse()?,
                    "min_step" => params.min_step = v.parse()?,
                    "step_fraction" => params.step_fraction = v.parse()?,
                    "coarse_stride" => params.coarse_stride = v.parse()?,
                    "smoothing" => params.smoothing = v.parse()?,
                    "coarse_iterations" => params.coarse_iterations = v.parse()?,
                    "coarse_step" => params.coarse_step = v.parse()?,
                    "search_radius" => params.search_radius = v.parse()?,
                    "search_levels" => params.search_levels = v.parse()?,
                    "deep_pyramid" => params.deep_pyramid = v.parse()?,
                    "coarse_from" => params.coarse_from = v.parse()?,
                    "coarse_smoothing" => params.coarse_smoothing = v.parse()?,
                    _ => bail!("unknown parameter {k}"),
                }
            }
            _ => pos.push(a.clone()),
        }
    }
    if pos.len() != 3 {
        bail!("usage: flow A.png B.png OUT.flo [--repeat N] [--set NAME=VALUE]...");
    }
    params.validate().map_err(anyhow::Error::msg)?;
    let a = image::open(&pos[0])
        .with_context(|| pos[0].clone())?
        .to_luma8();
    let b = image::open(&pos[1])
        .with_context(|| pos[1].clone())?
        .to_luma8();
    let (w, h) = a.dimensions();
    let mut dis = DisFlow::new(w, h, &params);
    let va = GrayView {
        width: w,
        height: h,
        stride: w as usize,
        data: a.as_raw(),
    };
    let vb = GrayView {
        width: b.width(),
        height: b.height(),
        stride: b.width() as usize,
        data: b.as_raw(),
    };
    let mut times = Vec::with_capacity(repeat.max(1));
    let mut cpu = Vec::with_capacity(repeat.max(1));
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        let c = cpu_time::ThreadTime::now();
        dis.compute(&va, &vb)?;
        cpu.push(c.elapsed().as_secs_f64() * 1e3);
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(|x, y| x.total_cmp(y));
    cpu.sort_by(|x, y| x.total_cmp(y));
    let out = PathBuf::from(&pos[2]);
    write_flo(&out, dis.flow())?;
    let png = out.with_extension("png");
    flow_to_color(dis.flow(), None)
        .save(&png)
        .with_context(|| png.display().to_string())?;
    println!(
        "flow {}x{} level {:?}: median {:.3} ms (min {:.3}), thread CPU median {:.3} ms, over {} runs -> {} and {}",
        w,
        h,
        dis.level(),
        times[times.len() / 2],
        times[0],
        cpu[cpu.len() / 2],
        times.len(),
        out.display(),
        png.display()
    );
    Ok(())
}
