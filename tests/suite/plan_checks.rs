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

/// Values outside the range they are used in, and inputs that are not what they claim,
/// are refused with wording that says what is wrong.
#[test]
fn out_of_range_values_are_refused_with_what_is_wrong() {
    let slice = |keys: &str| {
        with(
            "[transfer]",
            &format!("[[slice]]\naxis = \"z\"\n{keys}\n[transfer]"),
        )
    };
    let cases = [
        (
            with(
                "[transfer]",
                "[render]\nbackground = [1e300, 0, 3.5e38]\n[transfer]",
            ),
            "each component must be between 0 and 3.4e38",
        ),
        (
            slice("fraction = nan"),
            "slice fraction NaN must be a finite number",
        ),
        (
            slice("position = inf"),
            "slice position inf must be a finite number",
        ),
        (
            slice("fraction = 0.5\nrange = [nan, 1.0]"),
            "slice range [NaN, 1] must be two finite values",
        ),
        (
            slice("fraction = 0.5\nrange = [1.0, 1.0]"),
            "the first below the second",
        ),
        (
            with("path = \"f.####.exr\"", "path = \"\""),
            "test.toml:3:8: the output path is empty",
        ),
        (
            with("color = [[0, 1, 1, 1]]", "color = [[0, 1e7, 1, 1]]"),
            "colour component 10000000: colours must be between 0 and 1e6",
        ),
        (
            with("position = [0, 0, 5]", "position = [0, 0, 1e308]"),
            "camera position [0.0, 0.0, 1e308] must be finite and within 1e30",
        ),
        (
            with("[transfer]", "[render]\nstep = 1e-30\n[transfer]"),
            "voxel: steps below 0.0000001 voxel are refused",
        ),
        (
            with(
                "[transfer]",
                "[render]\nstep_unit = \"world\"\nstep = 1e-12\n[transfer]",
            ),
            "steps below 0.0000001 voxel are refused",
        ),
    ];
    for (text, want) in cases {
        let got = plan_error(&text);
        assert!(got.contains(want), "want `{want}` in `{got}`");
    }
}

/// A directory or a device named as the volume is not "missing": the error says what it is.
#[test]
fn a_volume_source_that_is_not_a_file_says_what_it_is() {
    let dir = crate::common::scratch("plan-source-kinds");
    for (source, want) in [
        (
            dir.display().to_string(),
            "is a directory, not a volume file",
        ),
        ("/dev/zero".to_string(), "is not a regular file"),
        (
            dir.join("missing.vti").display().to_string(),
            "does not exist",
        ),
    ] {
        let text = with("[volume.sphere]", &format!("[volume]\nsource = {source:?}"));
        let got = plan_error(&text);
        assert!(got.contains(want), "{source}: want `{want}` in `{got}`");
    }
}

/// Frames are refused before anything renders when they would ask for more samples than a
/// frame may take, with the figure.
#[test]
fn a_frame_asking_for_too_many_samples_is_refused_with_the_figure() {
    let text = with("[transfer]", "[output]\n[render]\nstep = 1e-6\n[transfer]")
        .replace("[output]\n[render]", "[render]")
        .replace(
            "frames = \"0-3\"",
            "frames = \"0-3\"\nwidth = 8192\nheight = 8192",
        );
    let p = crate::common::plan(&text);
    let e = p.check_frame(&p.frame(0)).unwrap_err();
    assert!(
        e.contains("asks for about") && e.contains("the most a frame may take is 1e13"),
        "{e}"
    );
    // The same frame at a sane step is fine.
    let ok = crate::common::plan(&text.replace("step = 1e-6", "step = 0.5"));
    ok.check_frame(&ok.frame(0)).unwrap();
}

/// A grid whose spacing underflows is the file's fault, not the scene step's.
#[test]
fn a_degenerate_spacing_is_blamed_on_the_file() {
    let dir = crate::common::scratch("plan-spacing");
    let vti = dir.join("tiny.vti");
    std::fs::write(
        &vti,
        r#"<?xml version="1.0"?>
<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">
  <ImageData WholeExtent="0 1 0 1 0 1" Origin="0 0 0" Spacing="5e-324 1 1">
    <Piece Extent="0 1 0 1 0 1">
      <PointData Scalars="v">
        <DataArray type="Float32" Name="v" format="ascii">0 1 0 1 0 1 0 1</DataArray>
      </PointData>
    </Piece>
  </ImageData>
</VTKFile>
"#,
    )
    .unwrap();
    let text = with(
        "[volume.sphere]",
        &format!("[volume]\nsource = {:?}", vti.display().to_string()),
    );
    let got = plan_error(&text);
    assert!(got.contains("tiny.vti") && got.contains("spacing"), "{got}");
    assert!(!got.contains("step"), "{got}");
}
