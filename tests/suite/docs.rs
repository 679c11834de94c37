//! Checks that keep the documentation true:
//!
//! - docs/scene.md documents exactly the keys the scene parser accepts, each in the section
//!   of its table (the keys come from the serde structs themselves, not from a list here);
//! - README.md and docs/*.md describe the product, not its development (no sessions,
//!   rounds, issue numbers or commit hashes), link only to files inside the repository that
//!   exist (and to headings that exist), and name only source files that exist;
//! - the README figures are what `scripts/make_figures` makes from the current code.

use crate::common::{repo, scratch, volbatch};
use serde::de::{self, DeserializeOwned, Deserializer, Visitor};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};

// ---------------------------------------------------------------------------------------
// The keys of a serde struct, without listing them by hand.

/// A deserializer that records the field names `deserialize_struct` is called with, then
/// fails: `T::deserialize(&mut FieldNames::default())` leaves T's keys (as written in the
/// file, after `rename`) in `fields`.
#[derive(Default)]
struct FieldNames {
    fields: Option<&'static [&'static str]>,
}

#[derive(Debug)]
struct Recorded;

impl std::fmt::Display for Recorded {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("field names recorded")
    }
}

impl std::error::Error for Recorded {}

impl de::Error for Recorded {
    fn custom<T: std::fmt::Display>(_: T) -> Self {
        Recorded
    }
}

impl<'de> Deserializer<'de> for &mut FieldNames {
    type Error = Recorded;

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Recorded> {
        Err(Recorded)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Recorded> {
        self.fields = Some(fields);
        Err(Recorded)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
        ignored_any
    }
}

/// The keys of the table that `T` mirrors.
fn keys_of<T: DeserializeOwned>() -> BTreeSet<String> {
    let mut names = FieldNames::default();
    let _ = T::deserialize(&mut names);
    let fields = names
        .fields
        .unwrap_or_else(|| panic!("{} is not a struct", std::any::type_name::<T>()));
    fields.iter().map(|s| s.to_string()).collect()
}

#[test]
fn field_names_are_recorded_from_the_derive() {
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct Probe {
        a: f64,
        #[serde(rename = "b-c")]
        b: Option<u32>,
    }
    let keys = keys_of::<Probe>();
    assert_eq!(keys, ["a", "b-c"].map(String::from).into());
}

/// Every table of the scene file: its TOML name and the struct the parser reads it into.
fn scene_tables() -> Vec<(&'static str, BTreeSet<String>)> {
    use volbatch::scene::*;
    vec![
        ("output", keys_of::<OutputSection>()),
        ("camera", keys_of::<CameraSection>()),
        ("camera.orbit", keys_of::<volbatch::scene::OrbitSection>()),
        ("camera.path", keys_of::<volbatch::scene::PathSection>()),
        ("volume", keys_of::<VolumeSection>()),
        ("volume.gaussian", keys_of::<GaussianParams>()),
        ("volume.sphere", keys_of::<SphereParams>()),
        ("volume.ramp", keys_of::<RampParams>()),
        ("volume.box", keys_of::<BoxParams>()),
        ("volume.marschner-lobb", keys_of::<MarschnerLobbParams>()),
        ("volume.grid", keys_of::<GridParams>()),
        ("transfer", keys_of::<TransferSection>()),
        ("transfer.levoy", keys_of::<LevoySection>()),
        ("render", keys_of::<RenderSection>()),
        ("shading", keys_of::<ShadingSection>()),
        ("light", keys_of::<LightSection>()),
        ("scattering", keys_of::<ScatteringSection>()),
        ("clip_plane", keys_of::<ClipPlaneSection>()),
        ("crop", keys_of::<CropSection>()),
        ("scalar_clip", keys_of::<ScalarClipSection>()),
        ("slice", keys_of::<SliceSection>()),
        ("slice.contours", keys_of::<ContourSection>()),
        ("isosurface", keys_of::<IsosurfaceSection>()),
        ("track", keys_of::<volbatch::scene::TrackSection>()),
    ]
}

// ---------------------------------------------------------------------------------------
// Markdown, as far as these checks need it.

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The lines of a Markdown text outside fenced code blocks, with their 1-based numbers.
fn prose_lines(text: &str) -> Vec<(usize, &str)> {
    let mut fenced = false;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced {
            out.push((i + 1, line));
        }
    }
    out
}

/// The `code spans` of a line.
fn code_spans(line: &str) -> Vec<&str> {
    line.split('`').skip(1).step_by(2).collect()
}

/// The cells of a table row (`| a | b |` -> ["a", "b"]); None for other lines.
fn table_cells(line: &str) -> Option<Vec<&str>> {
    let t = line.trim();
    if !t.starts_with('|') {
        return None;
    }
    let inner = t.trim_start_matches('|').trim_end_matches('|');
    // `\|` inside a cell is not a separator.
    let mut cells = Vec::new();
    let mut start = 0;
    let bytes = inner.as_bytes();
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'|' && (i == 0 || bytes[i - 1] != b'\\') {
            cells.push(inner[start..i].trim());
            start = i + 1;
        }
    }
    cells.push(inner[start..].trim());
    Some(cells)
}

/// GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a Markdown text's headings (a repeated heading gets `-1`, `-2`, ...).
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    for (_, line) in prose_lines(text) {
        if let Some(h) = heading(line) {
            let a = anchor(h.1);
            let n = seen.entry(a.clone()).or_insert(0);
            out.insert(if *n == 0 {
                a.clone()
            } else {
                format!("{a}-{n}")
            });
            *n += 1;
        }
    }
    out
}

/// (level, text) of an ATX heading.
fn heading(line: &str) -> Option<(usize, &str)> {
    let level = line.bytes().take_while(|&b| b == b'#').count();
    (level > 0 && level <= 6 && line[level..].starts_with(' '))
        .then(|| (level, line[level..].trim()))
}

/// The targets of the inline links and images of a line: `[text](target)`.
fn link_targets(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        match after.find(')') {
            Some(j) => {
                let target = after[..j].split_whitespace().next().unwrap_or("");
                out.push(target.to_string());
                rest = &after[j..];
            }
            None => break,
        }
    }
    out
}

/// README.md and every page under docs/.
fn doc_pages() -> Vec<PathBuf> {
    let mut pages = vec![repo().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(repo().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    pages.extend(docs);
    pages
}

/// The pages whose links are checked: the doc pages and the other top-level documents.
fn linked_pages() -> Vec<PathBuf> {
    let mut pages = doc_pages();
    for extra in ["CONTRIBUTING.md", "CHANGELOG.md"] {
        let p = repo().join(extra);
        if p.exists() {
            pages.push(p);
        }
    }
    pages
}

fn rel(path: &Path) -> String {
    path.strip_prefix(repo())
        .unwrap_or(path)
        .display()
        .to_string()
}

/// `a/b/../c` -> `a/c`, without touching the file system.
fn normalise(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

// ---------------------------------------------------------------------------------------
// docs/scene.md against the parser.

/// The keys docs/scene.md documents, per table: each `## `/`### ` heading that names tables
/// in code spans (`[output]`, `[[light]]`, `[volume.grid]`) owns the key tables below it, up
/// to the next heading. A key table's first column holds the keys (one or more code spans);
/// a table whose first two columns are `table | key` holds the keys of several tables, the
/// table named in the first column (empty: the row above's).
fn documented_keys(text: &str) -> BTreeMap<String, BTreeSet<String>> {
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut tables: Vec<String> = Vec::new();
    let mut header: Option<Vec<String>> = None;
    let mut row_table = String::new();
    for (_, line) in prose_lines(text) {
        if let Some((level, h)) = heading(line) {
            tables = if level >= 2 {
                code_spans(h)
                    .into_iter()
                    .filter(|s| s.starts_with('[') && s.ends_with(']'))
                    .map(|s| s.trim_matches(|c| c == '[' || c == ']').to_string())
                    .collect()
            } else {
                Vec::new()
            };
            for t in &tables {
                out.entry(t.clone()).or_default();
            }
            header = None;
            continue;
        }
        let Some(cells) = table_cells(line) else {
            header = None;
            continue;
        };
        if tables.is_empty() {
            continue;
        }
        let Some(head) = &header else {
            header = Some(cells.iter().map(|c| c.to_lowercase()).collect());
            continue;
        };
        if cells.iter().all(|c| c.chars().all(|ch| "-: ".contains(ch))) {
            continue; // the separator row
        }
        let multi = head.len() > 1 && head[0] == "table" && head[1] == "key";
        let (table, key_cell) = if multi {
            let named = code_spans(cells[0]);
            if let Some(t) = named.first() {
                row_table = t.trim_matches(|c| c == '[' || c == ']').to_string();
            } else if !cells[0].is_empty() {
                row_table = cells[0].trim_matches(|c| c == '[' || c == ']').to_string();
            }
            (row_table.clone(), cells[1])
        } else if head[0] == "key" {
            assert_eq!(
                tables.len(),
                1,
                "docs/scene.md: a key table under a heading that names several tables ({tables:?}) needs a `table` column"
            );
            (tables[0].clone(), cells[0])
        } else {
            continue; // not a key table (e.g. an equivalents table)
        };
        for key in code_spans(key_cell) {
            out.entry(table.clone())
                .or_default()
                .insert(key.to_string());
        }
    }
    out
}

#[test]
fn scene_reference_documents_every_key_the_parser_accepts_and_no_other() {
    let tables = scene_tables();
    // Every table of the scene file is in the list above.
    let top: BTreeSet<String> = tables
        .iter()
        .filter(|(name, _)| !name.contains('.'))
        .map(|(name, _)| name.to_string())
        .collect();
    let scene_file = keys_of::<volbatch::scene::SceneFile>();
    assert_eq!(
        scene_file, top,
        "SceneFile's tables and this test's list differ: add the new table's struct to scene_tables()"
    );
    // Every sub-table is a key of its parent.
    for (name, _) in &tables {
        if let Some((parent, key)) = name.rsplit_once('.') {
            let parent_keys = &tables.iter().find(|(n, _)| n == &parent).unwrap().1;
            assert!(parent_keys.contains(key), "[{parent}] has no key `{key}`");
        }
    }

    let text = read(&repo().join("docs/scene.md"));
    let documented = documented_keys(&text);
    let mut problems = Vec::new();
    for (name, keys) in &tables {
        let Some(doc) = documented.get(*name) else {
            problems.push(format!(
                "[{name}]: no section in docs/scene.md (a heading naming `[{name}]`)"
            ));
            continue;
        };
        for k in keys.difference(doc) {
            problems.push(format!(
                "[{name}] `{k}`: accepted by the parser, missing from its table in docs/scene.md"
            ));
        }
        for k in doc.difference(keys) {
            problems.push(format!(
                "[{name}] `{k}`: documented in docs/scene.md, not accepted by the parser"
            ));
        }
    }
    for name in documented.keys() {
        if !tables.iter().any(|(n, _)| n == name) {
            problems.push(format!(
                "docs/scene.md has a section for [{name}], which the scene file does not have"
            ));
        }
    }
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}

#[test]
fn documented_keys_are_read_from_sections_and_tables() {
    let text = "\
## `[a]`

| key | type |
| --- | --- |
| `x` | float |
| `y`, `z` | float |

```toml
| `not` | a key |
```

### Fields: `[a.p]`, `[a.q]`

| table | key | default |
| --- | --- | --- |
| `[a.p]` | `u` | 1 |
| | `v` | 2 |
| `[a.q]` | `w` | 3 |

## Other

| key | type |
| --- | --- |
| `ignored` | - |
";
    let keys = documented_keys(text);
    let get = |t: &str| keys[t].iter().cloned().collect::<Vec<_>>();
    assert_eq!(get("a"), ["x", "y", "z"]);
    assert_eq!(get("a.p"), ["u", "v"]);
    assert_eq!(get("a.q"), ["w"]);
    assert_eq!(keys.len(), 3);
}

// ---------------------------------------------------------------------------------------
// The pages describe the product, not its history, and link inside the repository.

/// Why a line narrates development, if it does.
fn narration(line: &str) -> Option<String> {
    // URLs may hold anything (a commit in someone else's repository).
    let text: String = line
        .split_whitespace()
        .filter(|w| !w.contains("http://") && !w.contains("https://"))
        .collect::<Vec<_>>()
        .join(" ");
    let words: Vec<String> = text
        .split(|c: char| !c.is_alphanumeric() && c != '#')
        .filter(|w| !w.is_empty())
        .map(|w| w.to_lowercase())
        .collect();
    for (i, w) in words.iter().enumerate() {
        let next = words.get(i + 1).map(String::as_str).unwrap_or("");
        let numbered = |s: &str| {
            let s = s.trim_start_matches('#');
            !s.is_empty() && s.chars().all(|c| c.is_ascii_digit())
        };
        if w == "session" || w == "sessions" {
            return Some(format!("\"{w}\""));
        }
        if (w == "issue" || w == "issues") && numbered(next) {
            return Some(format!("\"{w} {next}\""));
        }
        if w.starts_with("issue#") && numbered(&w[5..]) {
            return Some(format!("\"{w}\""));
        }
        if (w == "round" || w == "rounds") && numbered(next) {
            return Some(format!("\"{w} {next}\""));
        }
        let hex = w.len() >= 7
            && w.len() <= 40
            && w.chars().all(|c| c.is_ascii_hexdigit())
            && w.chars().any(|c| c.is_ascii_digit())
            && w.chars().any(|c| c.is_ascii_alphabetic());
        if hex {
            return Some(format!("a commit hash ({w})"));
        }
    }
    // "was 0.17 s, now 0.011 s" and "0.170 -> 0.011": before/after figures.
    let lower = text.to_lowercase();
    if let Some(i) = lower.find(" was ") {
        let rest = &lower[i + 5..];
        if rest.starts_with(|c: char| c.is_ascii_digit())
            && rest[..rest.len().min(60)].contains(" now ")
        {
            return Some("a \"was X, now Y\" figure".into());
        }
    }
    let spaced: Vec<&str> = lower.split_whitespace().collect();
    for w in spaced.windows(3) {
        let number = |s: &str| {
            let s = s.trim_end_matches(|c: char| !c.is_ascii_digit());
            !s.is_empty() && s.parse::<f64>().is_ok()
        };
        if w[1] == "->" && number(w[0]) && number(w[2]) {
            return Some(format!("a before/after figure ({} -> {})", w[0], w[2]));
        }
    }
    None
}

#[test]
fn narration_is_recognised() {
    for bad in [
        "Session 17 moves the eye.",
        "as measured in earlier sessions",
        "see issue 10",
        "Issue #8 allows 1.1x",
        "after round 3 of the work",
        "commit bf7616f added it",
        "(52137cd)",
        "the frame was 0.17 s and is now 0.011 s",
        "macrocells 0.170 -> 0.011 s",
    ] {
        assert!(narration(bad).is_some(), "not caught: {bad}");
    }
    for good in [
        "a round robin over the frames",
        "rounded to float",
        "the issue tracker",
        "`f.####.exr` -> `f.0007.exr`",
        "scene -> plan -> frame parameters",
        "a defaced file",
        "SHA-256 hashes such as 2d711642b726b04401627ca9fbac32f5c8530fb1903cc4db02258717921a4881",
        "[pbrt](https://github.com/mmp/pbrt-v4/commit/0123abc4567)",
        "0x7fff and 0xff",
        "opacity 1e-3 to 2e4",
    ] {
        assert!(
            narration(good).is_none(),
            "false alarm: {good}: {:?}",
            narration(good)
        );
    }
}

#[test]
fn pages_describe_the_product_not_its_development() {
    let mut problems = Vec::new();
    for page in doc_pages() {
        for (n, line) in read(&page).lines().enumerate() {
            if let Some(why) = narration(line) {
                problems.push(format!("{}:{}: {why}: {}", rel(&page), n + 1, line.trim()));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "the docs describe the product as it is; history belongs in git and CHANGELOG.md:\n{}",
        problems.join("\n")
    );
}

#[test]
fn links_point_at_files_and_headings_inside_the_repository() {
    let root = normalise(&repo());
    let mut problems = Vec::new();
    for page in linked_pages() {
        let text = read(&page);
        let dir = page.parent().unwrap();
        for (n, line) in prose_lines(&text) {
            for target in link_targets(line) {
                let at = format!("{}:{n}: ({target})", rel(&page));
                if target.starts_with("http://")
                    || target.starts_with("https://")
                    || target.starts_with("mailto:")
                {
                    continue;
                }
                let (file, fragment) = match target.split_once('#') {
                    Some((f, a)) => (f, Some(a)),
                    None => (target.as_str(), None),
                };
                let path = if file.is_empty() {
                    page.clone()
                } else {
                    normalise(&dir.join(file))
                };
                if !path.starts_with(&root) {
                    problems.push(format!("{at}: outside the repository"));
                    continue;
                }
                if !path.exists() {
                    problems.push(format!("{at}: no such file"));
                    continue;
                }
                if let Some(a) = fragment {
                    if path.extension().is_some_and(|e| e == "md")
                        && !anchors(&read(&path)).contains(a)
                    {
                        problems.push(format!("{at}: no heading #{a} in {}", rel(&path)));
                    }
                }
            }
        }
    }
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}

/// Repository paths named in code spans (`src/render/kernel.rs`, `scripts/test`), with one
/// `{a,b}` group expanded; paths with placeholders (`<scene>`, `*`, `#`) are left out.
fn named_paths(line: &str) -> Vec<String> {
    const ROOTS: [&str; 8] = [
        "src/",
        "scripts/",
        "tests/",
        "benches/",
        "docs/",
        "scenes/",
        "reference/",
        ".ci/",
    ];
    let mut out = Vec::new();
    for span in code_spans(line) {
        for word in span.split_whitespace() {
            let word = word.trim_end_matches([',', ';', ':', ')', '.']);
            let word = word.trim_start_matches('(');
            if !ROOTS.iter().any(|r| word.starts_with(r)) {
                continue;
            }
            if word.contains(['<', '*', '#', '$', '%']) || word.contains("NNNN") {
                continue;
            }
            match (word.find('{'), word.find('}')) {
                (Some(a), Some(b)) if a < b => {
                    for alt in word[a + 1..b].split(',') {
                        out.push(format!("{}{alt}{}", &word[..a], &word[b + 1..]));
                    }
                }
                _ => out.push(word.to_string()),
            }
        }
    }
    out
}

#[test]
fn named_source_files_exist() {
    let mut problems = Vec::new();
    for page in linked_pages() {
        for (n, line) in prose_lines(&read(&page)) {
            for p in named_paths(line) {
                if !repo().join(&p).exists() {
                    problems.push(format!("{}:{n}: `{p}` does not exist", rel(&page)));
                }
            }
        }
    }
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}

// ---------------------------------------------------------------------------------------
// The README figures.

fn png_pixels(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// Renders the given frames of `scenes/<scene>.toml` into `dir`, returns the EXR paths.
fn render_frames(dir: &Path, scene: &str, frames: &str) -> Vec<String> {
    let name = scene.replace('/', "_");
    let pattern = dir.join(format!("{name}.####.exr"));
    let (code, _, stderr) = volbatch(&[
        &format!("scenes/{scene}.toml"),
        "--frames",
        frames,
        "--output",
        pattern.to_str().unwrap(),
        "-q",
        "--no-manifest",
    ]);
    assert_eq!(code, 0, "{scene}: {stderr}");
    volbatch::anim::frames::parse_frames(frames)
        .unwrap()
        .iter()
        .map(|f| {
            dir.join(format!("{name}.{f:04}.exr"))
                .to_string_lossy()
                .into_owned()
        })
        .collect()
}

/// The figures `scripts/make_figures` writes, rendered again here the same way (the same
/// scenes and frames, `volbatch png`), must have the committed figures' pixels. When a
/// change moves pixels on purpose, run `scripts/make_figures` and commit the figures.
#[test]
fn readme_figures_are_what_make_figures_renders() {
    let script = read(&repo().join("scripts/make_figures"));
    let dir = scratch("docs-figures");
    let mut figures: Vec<(&str, Vec<String>)> = Vec::new();
    let models = [
        "emission",
        "absorption",
        "emission-absorption",
        "single-scattering",
        "single-scattering-unshadowed",
    ];
    assert!(
        script.contains(&models.join(" ")),
        "scripts/make_figures renders other models"
    );
    figures.push((
        "models.png",
        models
            .iter()
            .flat_map(|m| render_frames(&dir, &format!("models/{m}"), "0"))
            .collect(),
    ));
    assert!(script.contains(
        "png out/models/single-scattering.exr out/models/multiple-scattering.exr --exposure=-1"
    ));
    figures.push((
        "scattering.png",
        ["single-scattering", "multiple-scattering"]
            .iter()
            .flat_map(|m| render_frames(&dir, &format!("models/{m}"), "0"))
            .collect(),
    ));
    assert!(script.contains("frame.000{0,2,4,6}.exr"));
    figures.push((
        "quickstart.png",
        render_frames(&dir, "quickstart", "0,2,4,6"),
    ));
    let views = ["slice", "isosurface", "volume", "clipped"];
    assert!(script.contains("views=(slice isosurface volume clipped)"));
    let mut fields = vec!["builtin"];
    if repo().join("../shared/data/vtk/ironProt.vtk").exists() {
        fields.push("ironprot");
    }
    let compare: Vec<(String, Vec<String>)> = fields
        .iter()
        .map(|field| {
            (
                format!("compare_{field}.png"),
                views
                    .iter()
                    .flat_map(|v| render_frames(&dir, &format!("compare/{field}_{v}"), "0"))
                    .collect(),
            )
        })
        .collect();
    let mut stale = Vec::new();
    let all = figures
        .into_iter()
        .map(|(n, f)| (n.to_string(), f))
        .chain(compare);
    for (name, frames) in all {
        let out = dir.join(&name);
        let mut args: Vec<&str> = vec!["png"];
        args.extend(frames.iter().map(String::as_str));
        if name == "quickstart.png" {
            assert!(script.contains("frame.000{0,2,4,6}.exr --labels"));
            args.push("--labels");
        }
        if name == "scattering.png" {
            args.push("--exposure=-1");
        }
        args.extend(["-o", out.to_str().unwrap()]);
        let (code, _, stderr) = volbatch(&args);
        assert_eq!(code, 0, "{name}: {stderr}");
        if png_pixels(&out) != png_pixels(&repo().join("docs/figures").join(&name)) {
            stale.push(name);
        }
    }
    assert!(
        stale.is_empty(),
        "docs/figures/{{{}}} differ from a fresh render: run scripts/make_figures and commit them",
        stale.join(",")
    );
}
