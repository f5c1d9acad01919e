//! Per-sample files `interaction_id,t,<value>` (labels, as `mrldm data label`
//! writes them; decisions, as `mrldm data synth --decisions` does), and labelled
//! interactions from data and an optional label file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::data::Interaction;
use crate::labels::{self, Label};

/// A sample: its interaction id and the bits of its time `t`.
pub type SampleKey = (String, u64);

/// Why a per-sample file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SampleFileError {
    /// The file could not be opened.
    #[error("reading {}: {source}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: csv::Error,
    },
    /// A line is not `interaction_id,t,<value>` with a number `t` and a known value.
    #[error("{}:{line}: {message}", path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// The line (1 is the header).
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// Reads `interaction_id,t,<what>` into a map by sample; `parse` reads the
/// third column (`None`: an unknown value, an error naming file and line).
pub fn read<T>(
    path: &Path,
    what: &str,
    parse: impl Fn(&str) -> Option<T>,
) -> Result<HashMap<SampleKey, T>, SampleFileError> {
    // Flexible: a short row gets this function's message, not the reader's.
    let mut r = csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(path)
        .map_err(|source| SampleFileError::Open { path: path.into(), source })?;
    let mut out = HashMap::new();
    for (k, rec) in r.records().enumerate() {
        let line = k + 2;
        let bad = |message: String| SampleFileError::Line { path: path.into(), line, message };
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        let (Some(id), Some(t), Some(v)) = (rec.get(0), rec.get(1), rec.get(2)) else {
            return Err(bad(format!("expected interaction_id,t,{what}")));
        };
        let t: f64 = t.parse().map_err(|_| bad(format!("column t: {t:?} is not a number")))?;
        let v = parse(v).ok_or_else(|| bad(format!("unknown {what} {v:?}")))?;
        out.insert((id.to_string(), t.to_bits()), v);
    }
    Ok(out)
}

/// Each interaction with its labels: from the label file when one is given
/// (an interaction with a sample the file does not label is left out), else computed by the paper's
/// rule (`labels::label`). Interactions without labels are left out.
pub fn labelled<'a>(
    interactions: &'a [Interaction],
    labels_file: Option<&Path>,
) -> Result<Vec<(&'a Interaction, Vec<Label>)>, SampleFileError> {
    let given = labels_file.map(|p| read(p, "label", Label::parse)).transpose()?;
    let mut out = Vec::new();
    for it in interactions {
        let ls = match &given {
            Some(map) => it.samples.iter().map(|s| map.get(&(it.id.clone(), s.t.to_bits())).copied()).collect(),
            None => labels::label(it),
        };
        if let Some(ls) = ls {
            out.push((it, ls));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        std::io::Write::write_all(&mut f, text.as_bytes()).unwrap();
        f
    }

    #[test]
    fn reads_samples_and_names_the_bad_line() {
        let ok = file("interaction_id,t,label\na,0.1,do_nothing\na,0.2,yield_behind\n");
        let map = read(ok.path(), "label", Label::parse).unwrap();
        assert_eq!(map.get(&("a".to_string(), 0.2f64.to_bits())), Some(&Label::YieldBehind));
        for (text, line, what) in [
            ("interaction_id,t,label\na,0.1,do_nothing\na,x,do_nothing\n", 3, "not a number"),
            ("interaction_id,t,label\na,0.1,flying\n", 2, "unknown label \"flying\""),
            ("interaction_id,t,label\na,0.1\n", 2, "expected interaction_id,t,label"),
        ] {
            let f = file(text);
            let e = read(f.path(), "label", Label::parse).unwrap_err();
            assert!(matches!(e, SampleFileError::Line { line: l, .. } if l == line), "{e}");
            assert!(e.to_string().contains(what), "{e}");
        }
        let missing = read(Path::new("/nonexistent/labels.csv"), "label", Label::parse).unwrap_err();
        assert!(matches!(missing, SampleFileError::Open { .. }), "{missing}");
    }
}
