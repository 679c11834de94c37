//! `volbatch bench`'s frame-writing table: what encoding one rendered frame costs with each
//! `[output] compression`, on 1 and 2 threads, against the exr crate's own writer, in CPU
//! and wall seconds, with the file sizes.

use crate::output::Compression;
use crate::output::{encode_frame, encode_with_exr_crate, FrameMeta};
use crate::render::film::Film;
use std::time::Instant;

/// Seconds of CPU the process has used, all threads (also those that have exited, such as
/// the exr crate's compressor threads), from /proc/self/stat in USER_HZ (100) ticks.
fn process_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            // Fields after the command name, which is in parentheses and may hold spaces.
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
            Some(ticks / 100.0)
        })
        .unwrap_or(f64::NAN)
}

/// Median wall seconds of one `encode` and mean CPU seconds per call, over `runs` calls
/// (after one excluded), and the encoded size.
fn time(
    runs: usize,
    encode: impl Fn() -> Result<Vec<u8>, String>,
) -> Result<(f64, f64, usize), String> {
    let size = encode()?.len();
    let cpu0 = process_cpu_seconds();
    let mut walls = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        std::hint::black_box(encode()?);
        walls.push(t.elapsed().as_secs_f64());
    }
    let cpu = (process_cpu_seconds() - cpu0) / runs as f64;
    Ok((crate::tools::bench::median(&mut walls), cpu, size))
}

/// The table (markdown) for `film`, rendered in `render_seconds` on 1 thread; `meta` is the
/// frame's header with any compression.
pub fn table(
    film: &Film,
    meta: &FrameMeta,
    render_seconds: f64,
    runs: usize,
) -> Result<String, String> {
    let pool = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| format!("thread pool: {e}"))
    };
    let (one, two) = (pool(1)?, pool(2)?);
    let mut t = format!(
        "\nWriting one frame ({}x{}, {} channels; it rendered in {render_seconds:.4} s on 1 thread): median wall seconds of {runs} encodes, CPU seconds per encode (all threads), file size:\n\n",
        film.width,
        film.height,
        if film.error_aov { 6 } else { 5 }
    );
    t += "| compression | encoder | threads | wall s | CPU s | CPU / render | size MB |\n|---|---|---:|---:|---:|---:|---:|\n";
    let mut row =
        |c: Compression, encoder: &str, threads: &str, (wall, cpu, size): (f64, f64, usize)| {
            t += &format!(
                "| {} | {encoder} | {threads} | {wall:.4} | {cpu:.4} | {:.2} | {:.2} |\n",
                format!("{c:?}").to_lowercase(),
                cpu / render_seconds,
                size as f64 / 1e6
            );
        };
    for c in [
        Compression::None,
        Compression::Rle,
        Compression::Zips,
        Compression::Zip,
        Compression::Piz,
    ] {
        let meta = FrameMeta {
            compression: c,
            ..meta.clone()
        };
        for (pool, n) in [(&one, "1"), (&two, "2")] {
            row(
                c,
                "volbatch",
                n,
                pool.install(|| time(runs, || encode_frame(film, &meta)?.to_bytes()))?,
            );
        }
        if matches!(c, Compression::Zip | Compression::Zips) {
            // Its own pool, of every core, whatever the current one is.
            row(
                c,
                "exr crate",
                "all",
                time(runs, || encode_with_exr_crate(film, &meta))?,
            );
        }
    }
    Ok(t)
}
