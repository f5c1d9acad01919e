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
    /// A line could not be read (not UTF-8, say).
    #[error("{}:{line}: {source}", path.display())]
    Record {
        /// The file.
        path: PathBuf,
        /// The line (1 is the header).
        line: usize,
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
        let rec = rec.map_err(|source| SampleFileError::Record { path: path.into(), line, source })?;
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

/// Why labels could not be scored from earlier states.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HorizonError {
    /// Not a finite number of seconds >= 0.
    #[error("horizon {0} s: must be a finite number of seconds >= 0")]
    Invalid(f64),
    /// The interaction's samples are not evenly spaced, so "H seconds
    /// earlier" is not a sample.
    #[error(
        "interaction {id}: samples at {first} s and {second} s are not {dt_s} s apart like the first two; a horizon \
         needs evenly spaced samples"
    )]
    Uneven {
        /// The interaction.
        id: String,
        /// The two samples' times.
        first: f64,
        /// The later one.
        second: f64,
        /// The interaction's first interval.
        dt_s: f64,
    },
    /// The horizon is not a whole number of sample intervals.
    #[error("interaction {id}: the horizon {horizon_s} s is not a whole number of its {dt_s} s sample intervals")]
    NotWhole {
        /// The interaction.
        id: String,
        /// The horizon.
        horizon_s: f64,
        /// Its sample interval.
        dt_s: f64,
    },
}

/// Labelled interactions scored `horizon_s` seconds ahead: each label is
/// paired with the lag's state that many seconds earlier. An interaction
/// of `n` samples `m = horizon_s / dt` intervals long keeps its first
/// `n - m` samples, each with the label of the sample `m` later; one of
/// `m` samples or fewer is left out (no label has a state that early).
/// Any model then scores it as it scores data (states in order, so that
/// equilibrium continuity and decision windows run as they would), and
/// the baselines count the labels that are scored. `horizon_s = 0` gives
/// the data back unchanged.
pub fn ahead(
    labelled: &[(&Interaction, Vec<Label>)],
    horizon_s: f64,
) -> Result<Vec<(Interaction, Vec<Label>)>, HorizonError> {
    if !(horizon_s.is_finite() && horizon_s >= 0.0) {
        return Err(HorizonError::Invalid(horizon_s));
    }
    let mut out = Vec::with_capacity(labelled.len());
    for (it, labels) in labelled {
        let m = match horizon_steps(it, horizon_s)? {
            Some(m) => m,
            None => continue,
        };
        if it.samples.len() <= m {
            continue;
        }
        let n = it.samples.len() - m;
        let shifted = Interaction { id: it.id.clone(), samples: it.samples[..n].to_vec() };
        out.push((shifted, labels[m..].to_vec()));
    }
    Ok(out)
}

/// How many sample intervals `horizon_s` is in `it` (`None`: fewer than
/// two samples, nothing to score ahead).
fn horizon_steps(it: &Interaction, horizon_s: f64) -> Result<Option<usize>, HorizonError> {
    /// Times are read from text: equal to this.
    const TOLERANCE_S: f64 = 1e-6;
    if horizon_s == 0.0 {
        return Ok(Some(0));
    }
    let [a, b, ..] = it.samples.as_slice() else { return Ok(None) };
    let dt_s = b.t - a.t;
    for w in it.samples.windows(2) {
        if ((w[1].t - w[0].t) - dt_s).abs() > TOLERANCE_S {
            return Err(HorizonError::Uneven { id: it.id.clone(), first: w[0].t, second: w[1].t, dt_s });
        }
    }
    let m = (horizon_s / dt_s).round();
    if (m * dt_s - horizon_s).abs() > TOLERANCE_S {
        return Err(HorizonError::NotWhole { id: it.id.clone(), horizon_s, dt_s });
    }
    Ok(Some(m as usize))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Sample;

    fn interaction(id: &str, times: &[f64]) -> Interaction {
        use crate::data::Vehicle;
        use mrldm_model::lag::Kinematics;
        let car = |s: f64, d: f64| Vehicle { kin: Kinematics { s, d, v: 25.0 }, len: 4.8 };
        let sample =
            |t: f64| Sample { t, lag: car(t * 25.0, 0.0), merger: car(30.0, -3.5), leader: None, ramp_end_s: 300.0 };
        Interaction { id: id.into(), samples: times.iter().map(|&t| sample(t)).collect() }
    }

    #[test]
    fn ahead_pairs_each_label_with_the_state_h_seconds_earlier() {
        let times: Vec<f64> = (0..6).map(|k| k as f64 * 0.1).collect();
        let it = interaction("a", &times);
        let labels = vec![
            Label::DoNothing,
            Label::DoNothing,
            Label::YieldBehind,
            Label::GapClosing,
            Label::DoNothing,
            Label::YieldBehind,
        ];
        let short = interaction("b", &[0.0, 0.1]);
        let data = vec![(&it, labels.clone()), (&short, vec![Label::DoNothing; 2])];
        let same = ahead(&data, 0.0).unwrap();
        assert_eq!(same.len(), 2);
        assert_eq!(same[0].0, it);
        assert_eq!(same[0].1, labels);
        let two = ahead(&data, 0.2).unwrap();
        assert_eq!(two.len(), 1, "an interaction of two samples has no label 0.2 s after a state");
        assert_eq!(two[0].0.samples.len(), 4);
        assert_eq!(two[0].0.samples.last().unwrap().t, 0.30000000000000004);
        assert_eq!(two[0].1, labels[2..].to_vec());
    }

    #[test]
    fn ahead_refuses_what_is_not_a_whole_number_of_even_steps() {
        let even = interaction("a", &[0.0, 0.1, 0.2, 0.3]);
        let uneven = interaction("u", &[0.0, 0.1, 0.25]);
        let l = |n| vec![Label::DoNothing; n];
        assert!(matches!(ahead(&[(&even, l(4))], 0.15), Err(HorizonError::NotWhole { .. })));
        assert!(matches!(ahead(&[(&uneven, l(3))], 0.1), Err(HorizonError::Uneven { .. })));
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(ahead(&[(&even, l(4))], bad), Err(HorizonError::Invalid(_))));
        }
        // Uneven data are fine without a horizon.
        assert_eq!(ahead(&[(&uneven, l(3))], 0.0).unwrap().len(), 1);
    }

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
        // A line that is not UTF-8: the CSV reader's error, typed, with the line.
        let mut f = tempfile::NamedTempFile::new().unwrap();
        std::io::Write::write_all(&mut f, b"interaction_id,t,label\na,0.1,do_nothing\na,0.2,\xff\n").unwrap();
        let e = read(f.path(), "label", Label::parse).unwrap_err();
        assert!(matches!(e, SampleFileError::Record { line: 3, .. }), "{e}");
        let missing = read(Path::new("/nonexistent/labels.csv"), "label", Label::parse).unwrap_err();
        assert!(matches!(missing, SampleFileError::Open { .. }), "{missing}");
    }
}
