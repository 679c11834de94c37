//! Shared helpers for the integration tests: scenes from TOML text, rendering a frame.

use std::path::{Path, PathBuf};
use std::process::Command;
use volbatch::plan::Plan;
use volbatch::render::film::Film;
use volbatch::scene::Scene;

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A scratch directory under target/ unique to this test name.
pub fn scratch(name: &str) -> PathBuf {
    let dir = repo().join("target/test-scratch").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The plan of a scene given as text (paths relative to the repository root).
pub fn plan(text: &str) -> Plan {
    let scene =
        Scene::parse(&repo().join("test.toml"), text.to_string()).unwrap_or_else(|e| panic!("{e}"));
    Plan::new(&scene).unwrap_or_else(|e| panic!("{e}"))
}

/// The error planning a scene gives.
pub fn plan_error(text: &str) -> String {
    let scene = match Scene::parse(Path::new("test.toml"), text.to_string()) {
        Ok(s) => s,
        Err(e) => return e.message,
    };
    Plan::new(&scene)
        .expect_err("the scene should be rejected")
        .message
}

/// Renders frame `frame` of a plan.
pub fn render(plan: &Plan, frame: i64) -> Film {
    plan.renderer().render(&plan.volume, &plan.frame(frame))
}

/// Runs the `volbatch` binary in the repository root: (exit code, stdout, stderr).
pub fn volbatch(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_volbatch"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A box of value 1 spanning [-1, 1]^3 (9^3 grid), seen orthographically along -z so every
/// ray crosses it, on a `width` x `height` film with background (0.25, 0.5, 0.75).
pub fn box_scene(transfer: &str, render_keys: &str, width: u32, height: u32) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/box.exr"
width = {width}
height = {height}
[camera]
projection = "orthographic"
position = [0.0, 0.0, 5.0]
parallel_scale = 0.5
[volume.box]
value = 1.0
[volume.grid]
dimensions = [9, 9, 9]
[transfer]
{transfer}
[render]
early_termination = 0.0
background = [0.25, 0.5, 0.75]
{render_keys}
"#
    )
}

/// Whether this run is CI's (`CI=true`), where a test that cannot check what it is for fails
/// instead of skipping.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// Skips a test that needs `what` (printing why), or fails it under `CI=true`.
pub fn skip_or_fail(test: &str, what: &str) {
    assert!(
        !in_ci(),
        "{test}: {what}, and CI=true needs this test to run"
    );
    eprintln!("{test}: skipped: {what}");
}
