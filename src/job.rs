//! Rendering a sequence: for each frame of the job, evaluate its parameters, render the
//! film, write the EXR, and report progress (a bar on a terminal, a line per frame
//! otherwise).

use crate::anim::frame_params;
use crate::error::Result;
use crate::output::{write_frame, FrameMeta};
use crate::plan::Plan;
use crate::render::render_frame;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

/// What a finished frame reports.
#[derive(Clone, Debug)]
pub struct FrameReport {
    pub frame: i64,
    pub path: PathBuf,
    pub seconds: f64,
}

/// Renders `frames` of the plan, writing each to the plan's output pattern.
pub fn render_sequence(plan: &Plan, frames: &[i64], quiet: bool) -> Result<Vec<FrameReport>> {
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = ProgressBar::new(frames.len() as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{bar:40} {pos}/{len} frames  {elapsed} (eta {eta})  {msg}",
            )
            .expect("static template"),
        );
        bar
    });
    let mut reports = Vec::with_capacity(frames.len());
    for &frame in frames {
        let start = Instant::now();
        let params = frame_params(plan, frame);
        let film = render_frame(plan, &params);
        let seconds = start.elapsed().as_secs_f64();
        let path = plan.output.path(frame);
        let meta = FrameMeta {
            frame,
            scene_hash: plan.scene_hash.clone(),
            render_seconds: seconds,
            step: params.step,
            integrator: plan.settings.integrator.name().to_string(),
        };
        write_frame(&path, &film, &meta)?;
        match &bar {
            Some(bar) => {
                bar.set_message(format!("frame {frame}: {seconds:.2} s"));
                bar.inc(1);
            }
            None if !quiet => println!("frame {frame}: {} ({seconds:.3} s)", path.display()),
            None => {}
        }
        reports.push(FrameReport {
            frame,
            path,
            seconds,
        });
    }
    if let Some(bar) = bar {
        bar.finish();
    }
    Ok(reports)
}
