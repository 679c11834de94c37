//! The progressive preview (`render --preview`) against the full render.

use volbatch::plan::Plan;
use volbatch::render::preview::{film_difference, render_preview, PreviewOptions};
use volbatch::scene::Scene;

fn plan(width: u32, height: u32) -> Plan {
    let text = format!(
        r#"[output]
path = "f.####.exr"
width = {width}
height = {height}
frames = "0"
[camera]
position = [2.4, 1.8, 3.4]
focal_point = [0.0, 0.0, 0.0]
fov = 34.0
[volume.marschner-lobb]
[volume.grid]
dimensions = [24, 24, 24]
[transfer]
color = [[0.0, 0.1, 0.2, 0.8], [1.0, 1.0, 1.0, 0.9]]
opacity = [[0.0, 0.0], [0.5, 0.0], [0.6, 0.8], [1.0, 0.8]]
unit_distance = 0.1
[shading]
[render]
step = 0.5
"#
    );
    Plan::new(&Scene::parse(&std::env::temp_dir().join("preview.toml"), text).unwrap()).unwrap()
}

#[test]
fn threshold_zero_equals_the_full_render_bit_for_bit() {
    // Odd sizes: lattice points do not reach the last row and column.
    let plan = plan(37, 29);
    let frame = plan.frame(0);
    let full = plan.renderer().render(&plan.volume, &frame);
    let mut first_seen = false;
    let renderer = plan.renderer();
    let (film, stats) = render_preview(
        &renderer,
        &plan.volume,
        &frame,
        PreviewOptions {
            level: 3,
            threshold: 0.0,
        },
        |f| {
            first_seen = f.width == 37 && f.height == 29;
        },
    );
    assert!(first_seen);
    assert_eq!(stats.traced, 37 * 29);
    // The progress bar's tile counter has the frame's 3 x 2 tiles of 16 pixels.
    let tiles = renderer.tiles_done();
    assert_eq!(tiles.load(std::sync::atomic::Ordering::Relaxed), 3 * 2);
    assert_eq!(film.pixels.len(), full.pixels.len());
    for (a, b) in film.pixels.iter().zip(&full.pixels) {
        assert_eq!(a.rgba.map(f32::to_bits), b.rgba.map(f32::to_bits));
        assert_eq!(a.depth.to_bits(), b.depth.to_bits());
    }
}

#[test]
fn adaptive_preview_traces_fewer_pixels_and_stays_close() {
    let plan = plan(64, 48);
    let frame = plan.frame(0);
    let full = plan.renderer().render(&plan.volume, &frame);
    let (film, stats) = render_preview(
        &plan.renderer(),
        &plan.volume,
        &frame,
        PreviewOptions {
            level: 3,
            threshold: 0.05,
        },
        |_| {},
    );
    assert!(stats.traced < 64 * 48, "traced {}", stats.traced);
    let (_, mean) = film_difference(&film, &full);
    assert!(mean < 0.05, "mean error {mean}");
}

/// A frame a preview wrote before its last pass says so in its header, so `--resume`
/// renders it again, while the finished frame (EXR or PNG) counts as complete.
#[test]
fn resume_renders_a_frame_left_at_a_preview_pass_again() {
    use volbatch::job::farm::frame_is_complete;
    use volbatch::output::{write_frame, FrameMeta};
    let plan = plan(16, 12);
    let film = plan.renderer().render(&plan.volume, &plan.frame(0));
    let dir = crate::common::scratch("resume-partial");
    for name in ["f.exr", "f.png"] {
        let path = dir.join(name);
        let meta = plan.frame_meta(0, 0.5, 0.1);
        let size = (16, 12);
        write_frame(
            &path,
            &film,
            &FrameMeta {
                partial: true,
                ..meta.clone()
            },
        )
        .unwrap();
        assert!(
            !frame_is_complete(&path, &plan.scene_hash, 0, size),
            "{name}: a pass"
        );
        write_frame(&path, &film, &meta).unwrap();
        assert!(
            frame_is_complete(&path, &plan.scene_hash, 0, size),
            "{name}: finished"
        );
    }
}
