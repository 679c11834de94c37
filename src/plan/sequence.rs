//! `[volume] source = "x.####.vti"` / `sources = [...]` -> a [`VolumeSequence`].

use crate::anim::sequence::{SequenceFiles, VolumeSequence};
use crate::error::Result;
use crate::output::OutputPattern;
use crate::scene::{Evaluate, Scene};

/// True when a `source` path names a numbered sequence (`#` or `%0Nd`).
pub fn is_pattern(source: &str) -> bool {
    OutputPattern::parse(source).is_ok_and(|p| p.has_placeholder())
}

/// Resolves the sequence keys of `[volume]`, or None for a single file / procedural field.
pub fn plan_sequence(scene: &Scene) -> Result<Option<VolumeSequence>> {
    let v = &scene.file.volume;
    let base = scene.base_dir();
    let files = match (&v.source, &v.sources) {
        (Some(_), Some(list)) => {
            return Err(scene.error_at(list.span(), "use either `source` or `sources`, not both"))
        }
        (Some(s), None) if is_pattern(s.get_ref()) => {
            let full = super::normalised(&base.join(s.get_ref()));
            SequenceFiles::Pattern(
                OutputPattern::parse(&full.to_string_lossy())
                    .map_err(|m| scene.error_at(s.span(), m))?,
            )
        }
        (None, Some(list)) => {
            if list.get_ref().is_empty() {
                return Err(scene.error_at(list.span(), "`sources` is empty"));
            }
            SequenceFiles::List(
                list.get_ref()
                    .iter()
                    .map(|p| super::normalised(&base.join(p)))
                    .collect(),
            )
        }
        _ => {
            let stray = [
                v.frame_offset.as_ref().map(|k| k.span()),
                v.frame_step.as_ref().map(|k| k.span()),
            ];
            if let Some(key) = stray.into_iter().flatten().next() {
                return Err(scene.error_at(
                    key,
                    "`frame_offset` and `frame_step` need a numbered `source` (`####`) or `sources`",
                ));
            }
            return Ok(None);
        }
    };
    let procedural = v.gaussian.is_some()
        || v.sphere.is_some()
        || v.ramp.is_some()
        || v.constant_box.is_some()
        || v.marschner_lobb.is_some()
        || v.grid
            .as_ref()
            .is_some_and(|g| g.get_ref().params().is_some())
        || v.evaluate == Evaluate::Analytic;
    if procedural {
        return Err(scene.error_at(
            0..0,
            "[volume] has a file sequence and a procedural table (or `grid`/`evaluate`); keep one",
        ));
    }
    let frame_step = match &v.frame_step {
        Some(s) if !(s.get_ref().is_finite() && *s.get_ref() != 0.0) => {
            return Err(scene.error_at(s.span(), "frame_step must be finite and non-zero"))
        }
        Some(s) => *s.get_ref(),
        None => 1.0,
    };
    Ok(Some(VolumeSequence {
        files,
        frame_offset: v.frame_offset.as_ref().map_or(0, |o| *o.get_ref()),
        frame_step,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbered_sources_are_patterns() {
        assert!(is_pattern("x.####.vti") && is_pattern("x.%04d.vti") && !is_pattern("x.vti"));
    }
}
