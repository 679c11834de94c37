//! Progress reporting for a render job: an indicatif bar on a terminal, or one JSON object
//! per line on stdout (for farm managers' log parsers: Deadline, OpenCue, Slurm logs), or
//! nothing. Events in, text out; the job ([`crate::job`]) decides when each event happens.
//!
//! JSON lines (every object has `"event"`; see docs/farm.md):
//! ```text
//! {"event":"job","frames":8,"todo":8,"scene_hash":"…","frames_in_flight":1}
//! {"event":"frame_started","frame":3}
//! {"event":"frame_finished","frame":3,"file":"out/f.0003.exr","seconds":0.21,"samples":131072,"done":4,"total":8,"progress":0.5}
//! {"event":"frame_skipped","frame":2,"file":"out/f.0002.exr","reason":"resume"}
//! {"event":"frame_failed","frame":5,"error":"…"}
//! {"event":"summary","rendered":7,"skipped":0,"failed":[5],"seconds":1.9,"interrupted":null,"manifest":"out/f.manifest.json"}
//! ```

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Value};
use std::io::{IsTerminal, Write};
use std::sync::Mutex;

/// `--progress`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ProgressMode {
    /// A bar when stdout is a terminal, JSON lines otherwise.
    #[default]
    Auto,
    /// An indicatif bar on stderr.
    Bar,
    /// One JSON object per line on stdout.
    Json,
    /// Nothing (errors still go to stderr).
    None,
}

enum Sink {
    Bar(ProgressBar),
    Json(Mutex<std::io::Stdout>),
    None,
}

/// Thread-safe (frames may be in flight in parallel).
pub struct Progress {
    sink: Sink,
    total: usize,
    done: Mutex<usize>,
}

impl Progress {
    pub fn new(mode: ProgressMode, total: usize) -> Progress {
        let mode = match mode {
            ProgressMode::Auto if std::io::stdout().is_terminal() => ProgressMode::Bar,
            ProgressMode::Auto => ProgressMode::Json,
            m => m,
        };
        let sink = match mode {
            ProgressMode::Bar => {
                let bar = ProgressBar::new(total as u64);
                bar.set_style(
                    ProgressStyle::with_template(
                        "{bar:40} {pos}/{len} frames  {elapsed} (eta {eta})  {msg}",
                    )
                    .expect("static template"),
                );
                Sink::Bar(bar)
            }
            ProgressMode::Json => Sink::Json(Mutex::new(std::io::stdout())),
            ProgressMode::None | ProgressMode::Auto => Sink::None,
        };
        Progress {
            sink,
            total,
            done: Mutex::new(0),
        }
    }

    fn line(&self, v: Value) {
        if let Sink::Json(out) = &self.sink {
            let mut out = out.lock().unwrap_or_else(|e| e.into_inner());
            let _ = writeln!(out, "{v}");
            let _ = out.flush();
        }
    }

    fn count(&self) -> usize {
        let mut d = self.done.lock().unwrap_or_else(|e| e.into_inner());
        *d += 1;
        *d
    }

    pub fn job(&self, info: Value) {
        let mut v = json!({"event": "job"});
        merge(&mut v, info);
        self.line(v);
    }

    pub fn started(&self, frame: i64) {
        self.line(json!({"event": "frame_started", "frame": frame}));
    }

    /// A rendered frame: its samples (ray segments asked for) and, for integrators that
    /// estimate it, the largest per-pixel error estimate.
    pub fn finished(
        &self,
        frame: i64,
        file: &str,
        seconds: f64,
        samples: Option<u64>,
        error_estimate: Option<f64>,
    ) {
        let done = self.count();
        match &self.sink {
            Sink::Bar(bar) => {
                bar.set_message(format!("frame {frame}: {seconds:.2} s"));
                bar.inc(1);
            }
            _ => self.line(json!({
                "event": "frame_finished", "frame": frame, "file": file, "seconds": seconds,
                "samples": samples, "error_estimate": error_estimate, "done": done, "total": self.total,
                "progress": done as f64 / self.total.max(1) as f64,
            })),
        }
    }

    pub fn skipped(&self, frame: i64, file: &str) {
        let done = self.count();
        match &self.sink {
            Sink::Bar(bar) => bar.inc(1),
            _ => self.line(json!({
                "event": "frame_skipped", "frame": frame, "file": file, "reason": "resume",
                "done": done, "total": self.total,
            })),
        }
    }

    pub fn failed(&self, frame: i64, error: &str) {
        let done = self.count();
        match &self.sink {
            Sink::Bar(bar) => {
                bar.println(format!("volbatch: frame {frame} failed: {error}"));
                bar.inc(1);
            }
            Sink::Json(_) => self.line(json!({
                "event": "frame_failed", "frame": frame, "error": error,
                "done": done, "total": self.total,
            })),
            Sink::None => eprintln!("volbatch: frame {frame} failed: {error}"),
        }
    }

    /// A note for the user (a bar prints it above itself; JSON gets a `message` event).
    pub fn message(&self, text: &str) {
        match &self.sink {
            Sink::Bar(bar) => bar.println(text),
            Sink::Json(_) => self.line(json!({"event": "message", "text": text})),
            Sink::None => {}
        }
    }

    pub fn summary(&self, summary: Value) {
        if let Sink::Bar(bar) = &self.sink {
            bar.finish();
            let s = &summary;
            eprintln!(
                "{} rendered, {} skipped, {} failed in {:.2} s",
                s["rendered"],
                s["skipped"],
                s["failed"].as_array().map_or(0, Vec::len),
                s["seconds"].as_f64().unwrap_or(0.0)
            );
        }
        let mut v = json!({"event": "summary"});
        merge(&mut v, summary);
        self.line(v);
    }
}

fn merge(into: &mut Value, from: Value) {
    if let (Value::Object(a), Value::Object(b)) = (into, from) {
        a.extend(b);
    }
}
