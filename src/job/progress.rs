//! Progress reporting for a render job: an indicatif bar on a terminal, or one JSON object
//! per line on stdout (for farm managers' log parsers: Deadline, OpenCue, Slurm logs), or
//! nothing. Events in, text out; the job ([`crate::job`]) decides when each event happens.
//!
//! The bar measures work in tiles of the frames to render (not the frames skipped by
//! `--resume`), read from the renderer's tile counter while frames render, so it moves
//! within a frame and its ETA comes from the frames actually rendered; its prefix counts
//! frames done (rendered, skipped or failed) of the job's.
//!
//! JSON lines (every object has `"event"`; see docs/farm.md):
//! ```text
//! {"event":"job","frames":8,"todo":8,"scene_hash":"…","frames_in_flight":1,"warnings":[]}
//! {"event":"frame_started","frame":3}
//! {"event":"frame_finished","frame":3,"file":"out/f.0003.exr","seconds":0.21,"samples":131072,"done":4,"total":8,"progress":0.5}
//! {"event":"preview_pass","frame":3,"file":"out/f.0003.exr","paths":16,"seconds":0.05}
//! {"event":"frame_skipped","frame":2,"file":"out/f.0002.exr","reason":"resume"}
//! {"event":"frame_failed","frame":5,"error":"…"}
//! {"event":"summary","rendered":7,"skipped":0,"failed":[5],"seconds":1.9,"interrupted":null,"manifest":"out/f.manifest.json","peak_rss_bytes":52871168}
//! ```

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Value};
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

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
    /// Stops the thread that moves the bar with the tile counter.
    watching: Mutex<Option<(Arc<AtomicBool>, std::thread::JoinHandle<()>)>>,
    /// Where the frames go, for the terminal summary.
    folder: Mutex<Option<String>>,
}

impl Progress {
    /// Progress of a job of `total` frames.
    pub fn new(mode: ProgressMode, total: usize) -> Progress {
        let mode = match mode {
            ProgressMode::Auto if std::io::stdout().is_terminal() => ProgressMode::Bar,
            ProgressMode::Auto => ProgressMode::Json,
            m => m,
        };
        let sink = match mode {
            ProgressMode::Bar => {
                Sink::Bar(Progress::empty_bar(indicatif::ProgressDrawTarget::stderr()))
            }
            ProgressMode::Json => Sink::Json(Mutex::new(std::io::stdout())),
            ProgressMode::None | ProgressMode::Auto => Sink::None,
        };
        Progress::with_sink(sink, total)
    }

    fn with_sink(sink: Sink, total: usize) -> Progress {
        let p = Progress {
            sink,
            total,
            done: Mutex::new(0),
            watching: Mutex::new(None),
            folder: Mutex::new(None),
        };
        if let Sink::Bar(bar) = &p.sink {
            bar.set_prefix(format!("0/{total}"));
        }
        p
    }

    /// The bar drawn to `target`, empty until the job's tiles are known
    /// ([`Progress::track_tiles`]): a bar of length 0 would be drawn full.
    fn empty_bar(target: indicatif::ProgressDrawTarget) -> ProgressBar {
        let bar = ProgressBar::with_draw_target(Some(1), target);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {prefix} frames  {elapsed} (eta {eta})  {msg}")
                .expect("static template"),
        );
        bar
    }

    /// A bar drawn nowhere, for tests of what it shows.
    #[cfg(test)]
    fn hidden_bar(total: usize) -> Progress {
        let bar = Progress::empty_bar(indicatif::ProgressDrawTarget::hidden());
        Progress::with_sink(Sink::Bar(bar), total)
    }

    /// The bar's work: `tiles` tiles to render (those of the frames not skipped), counted
    /// by `counter` as the renderer finishes them; a thread moves the bar with it.
    pub fn track_tiles(&self, tiles: u64, counter: Arc<AtomicU64>) {
        let Sink::Bar(bar) = &self.sink else { return };
        let start = counter.load(Ordering::Relaxed);
        bar.set_length(tiles);
        bar.set_position(0);
        bar.reset_eta();
        let stop = Arc::new(AtomicBool::new(false));
        let (bar, flag) = (bar.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            while !flag.load(Ordering::Relaxed) {
                bar.set_position(counter.load(Ordering::Relaxed) - start);
                std::thread::sleep(Duration::from_millis(100));
            }
            bar.set_position(counter.load(Ordering::Relaxed) - start);
        });
        *self.watching.lock().unwrap_or_else(|e| e.into_inner()) = Some((stop, thread));
    }

    /// The folder the frames go to, named by the terminal summary.
    pub fn set_folder(&self, folder: String) {
        *self.folder.lock().unwrap_or_else(|e| e.into_inner()) = Some(folder);
    }

    /// Stops moving the bar with the tile counter (after its last reading).
    fn stop_tracking(&self) {
        let watching = self
            .watching
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take();
        if let Some((stop, thread)) = watching {
            stop.store(true, Ordering::Relaxed);
            let _ = thread.join();
        }
    }

    /// Frames done, shown in the bar's prefix.
    fn show_done(&self, done: usize) {
        if let Sink::Bar(bar) = &self.sink {
            bar.set_prefix(format!("{done}/{}", self.total));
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
                self.show_done(done);
            }
            _ => self.line(json!({
                "event": "frame_finished", "frame": frame, "file": file, "seconds": seconds,
                "samples": samples, "error_estimate": error_estimate, "done": done, "total": self.total,
                "progress": done as f64 / self.total.max(1) as f64,
            })),
        }
    }

    /// A preview pass of multiple scattering written: the frame with `paths` paths per
    /// pixel, `seconds` after the frame started.
    pub fn pass(&self, frame: i64, file: &str, paths: u32, seconds: f64) {
        match &self.sink {
            Sink::Bar(bar) => bar.set_message(format!("frame {frame}: {paths} paths per pixel")),
            _ => self.line(json!({
                "event": "preview_pass", "frame": frame, "file": file, "paths": paths,
                "seconds": seconds,
            })),
        }
    }

    pub fn skipped(&self, frame: i64, file: &str) {
        let done = self.count();
        match &self.sink {
            Sink::Bar(_) => self.show_done(done),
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
                self.show_done(done);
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
        self.stop_tracking();
        if let Sink::Bar(bar) = &self.sink {
            // Left where the work got to (an interrupted job's bar is not filled).
            bar.abandon();
            eprintln!("{}", self.summary_line(&summary));
        }
        let mut v = json!({"event": "summary"});
        merge(&mut v, summary);
        self.line(v);
    }
}

impl Progress {
    /// The terminal's one-line summary: what was rendered, and where it went.
    fn summary_line(&self, s: &Value) -> String {
        let count = |k: &str| s[k].as_u64().unwrap_or(0);
        let mut line = format!(
            "{} rendered, {} skipped, {} failed",
            count("rendered"),
            count("skipped"),
            s["failed"].as_array().map_or(0, Vec::len)
        );
        if count("not_rendered") > 0 {
            line += &format!(", {} not rendered", count("not_rendered"));
        }
        line += &format!(" in {:.2} s", s["seconds"].as_f64().unwrap_or(0.0));
        if let Some(folder) = self
            .folder
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
        {
            line += &format!("; frames in {folder}");
        }
        line
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.stop_tracking();
    }
}

fn merge(into: &mut Value, from: Value) {
    if let (Value::Object(a), Value::Object(b)) = (into, from) {
        a.extend(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bar(p: &Progress) -> &ProgressBar {
        match &p.sink {
            Sink::Bar(b) => b,
            _ => unreachable!(),
        }
    }

    /// The bar counts the tiles of the frames rendered (skipped frames are not work), its
    /// prefix the frames done, and an interrupted job's bar stays where the work got to.
    #[test]
    fn the_bar_shows_the_work_done_not_the_total() {
        let p = Progress::hidden_bar(10);
        assert_eq!(
            (bar(&p).position(), bar(&p).length()),
            (0, Some(1)),
            "drawn empty, not full, before the job's tiles are known"
        );
        p.set_folder("out/shot/".into());
        p.skipped(0, "f.0000.exr");
        p.skipped(1, "f.0001.exr");
        let tiles = Arc::new(AtomicU64::new(500));
        p.track_tiles(8 * 4, tiles.clone());
        assert_eq!(bar(&p).length(), Some(32));
        assert_eq!(bar(&p).prefix(), "2/10");
        // Half a frame's tiles: the bar moves within the frame (the watcher's last reading,
        // taken when it stops, is the counter's).
        tiles.fetch_add(2, Ordering::Relaxed);
        p.stop_tracking();
        assert_eq!(bar(&p).position(), 2);
        p.finished(2, "f.0002.exr", 0.5, None, None);
        assert_eq!(bar(&p).prefix(), "3/10");
        let summary = json!({"rendered": 1, "skipped": 2, "failed": [], "not_rendered": 7,
            "seconds": 1.5, "interrupted": "SIGINT"});
        p.summary(summary.clone());
        assert_eq!(bar(&p).position(), 2, "not filled to the total");
        assert_eq!(bar(&p).length(), Some(32));
        assert_eq!(
            p.summary_line(&summary),
            "1 rendered, 2 skipped, 0 failed, 7 not rendered in 1.50 s; frames in out/shot/"
        );
    }
}
