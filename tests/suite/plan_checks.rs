//! Scene validation in the planner: each bad value is rejected with its location.

use crate::common::plan_error;

const BASE: &str = r#"
[output]
path = "f.####.exr"
frames = "0-3"
[camera]
position = [0, 0, 5]
[volume.sphere]
[transfer]
color = [[0, 1, 1, 1]]
opacity = [[0, 0.5]]
"#;

fn with(from: &str, to: &str) -> String {
    assert!(BASE.contains(from));
    BASE.replacen(from, to, 1)
}

#[test]
fn semantic_errors_point_at_the_value() {
    let cases = [
        (with("position = [0, 0, 5]", "position = [0, 0, 0]"), "test.toml:6:12: camera position and focal_point must differ"),
        (with("position = [0, 0, 5]", "position = [0, 0, 5]\nup = [0, 0, 1]"), "test.toml:6:12: camera up is parallel"),
        (with("opacity = [[0, 0.5]]", "opacity = [[0, 1.5]]"), "test.toml:10:11: opacity values must be in [0, 1]"),
        (with("opacity = [[0, 0.5]]", "opacity = [[1, 0.5], [0, 0.2]]"), "test.toml:10:11: opacity: node values must not decrease"),
        (with("opacity = [[0, 0.5]]", "extinction = [[0, 1]]\nopacity = [[0, 0.5]]"), "test.toml:9:9: [transfer] needs exactly one of"),
        (with("frames = \"0-3\"", "frames = \"0-3x0\""), "test.toml:4:10: bad frame item `0-3x0`"),
        (with("frames = \"0-3\"", "frames = \"0-3\"\ncompression = \"b44\""), "test.toml:5:15: unknown variant `b44`, expected one of `none`, `rle`, `zips`, `zip`, `piz`"),
        (with("path = \"f.####.exr\"", "path = \"f.exr\""), "test.toml:3:8: the output path has no `#`"),
        (with("[volume.sphere]", "[volume.sphere]\n[volume.box]"), "[volume] needs exactly one of `source` or a procedural table"),
        (with("[volume.sphere]", "[volume.sphere]\n[volume.grid]\ndimensions = [1, 4, 4]"), "test.toml:8:1: grid dimensions [1, 4, 4]"),
        (with("[volume.sphere]", "[volume]\narray = \"x\"\n[volume.sphere]"), "test.toml:8:9: `array` and `component` apply to a file"),
        (with("[volume.sphere]", "[volume.gaussian]\nsigma = 0.0"), "test.toml:7:1: procedural parameters"),
        (with("[transfer]", "[[light]]\nkind = \"point\"\ndirection = [0, 0, 1]\nposition = [0, 0, 2]\n[transfer]"), "`direction` does not apply to a \"point\" light"),
    ];
    for (text, want) in cases {
        let got = plan_error(&text);
        assert!(got.contains(want), "want `{want}` in `{got}`");
    }
}
