//! `gaze2act bench segment`: time of the configured segmenter (`grounding.segmenter` of a
//! perception config) on one rendered simulated robot frame — a point prompt at the object's
//! most interior pixel (the ego click) and the automatic candidates of the whole frame (the
//! robot view at a trigger) — at each CPU thread count asked for. Before timing, each mode's
//! answer is checked against the object's ground-truth mask, so a fast but wrong segmenter
//! shows.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use gaze2act_perception::{Mask, PerceptionError};

use crate::bench_timing::time_stage_warm;
use crate::bench_track::SimFrameArgs;

#[derive(Args)]
pub struct SegmentBenchArgs {
    #[command(flatten)]
    frame: SimFrameArgs,
    /// Timed calls per mode (after 2 untimed ones).
    #[arg(long, default_value_t = 20)]
    iters: usize,
    /// Perception config whose `grounding.segmenter` is timed; the default graph one without.
    #[arg(long)]
    config: Option<PathBuf>,
    /// libtorch CPU threads, comma-separated; each count is timed in turn.
    #[arg(long, default_value = "2", value_delimiter = ',')]
    threads: Vec<i32>,
}

pub fn run(args: SegmentBenchArgs) -> Result<()> {
    let segmenter = crate::segment_cmd::configured_segmenter(args.config.as_deref())?;
    let (frame, truth) = crate::bench_track::render_case(&args.frame)?;
    let click = truth
        .interior_point()
        .context("the object's mask is empty in the rendered frame")?;
    let best_iou = |masks: &[Mask]| masks.iter().map(|m| m.iou(&truth)).fold(0.0, f32::max);
    let at_point = segmenter.at_point(&frame, click)?;
    let automatic = segmenter.automatic(&frame)?;
    eprintln!("machine: {}", crate::bench_cmd::machine());
    eprintln!(
        "case: {}x{} frame of {}, {} mask {} px, click ({:.1}, {:.1}); segmenter {}",
        args.frame.size.0,
        args.frame.size.1,
        args.frame.scene.display(),
        args.frame.object,
        truth.area(),
        click.u,
        click.v,
        segmenter.name()
    );
    eprintln!(
        "check: point prompt {} masks, best IoU {:.3}; automatic {} candidates ({} objects), best IoU {:.3}",
        at_point.len(),
        best_iou(&at_point),
        automatic.candidates.len(),
        automatic.objects.len(),
        best_iou(&automatic.candidates)
    );

    for &threads in &args.threads {
        anyhow::ensure!(
            threads > 0,
            "--threads {threads}: thread counts must be positive"
        );
        tch::set_num_threads(threads);
        let tag = |mode: &str| format!("segment-{mode}/{}/{threads}t", segmenter.name());
        let mut failure: Option<PerceptionError> = None;
        let mut record = |r: Result<(), PerceptionError>| {
            if let Err(e) = r {
                failure.get_or_insert(e);
            }
        };
        let point = time_stage_warm(&tag("point"), args.frame.size, args.iters, 2, || {
            record(segmenter.at_point(&frame, click).map(drop));
        });
        let auto = time_stage_warm(&tag("automatic"), args.frame.size, args.iters, 2, || {
            record(segmenter.automatic(&frame).map(drop));
        });
        if let Some(e) = failure {
            return Err(e).context("segmenting failed while timing");
        }
        println!("{}", point.json_line());
        println!("{}", auto.json_line());
    }
    Ok(())
}
