//! Lag-merger interaction data (docs/CALIBRATION.md): reading and validating the CSV.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use mrldm_model::model::{GameState, Kinematics};
use mrldm_model::rglc::{LeaderGaps, RglcState};

/// The columns, all required in the header (in any order).
pub const COLUMNS: [&str; 15] = [
    "interaction_id",
    "t",
    "lag_s",
    "lag_d",
    "lag_v",
    "lag_len",
    "merger_s",
    "merger_d",
    "merger_v",
    "merger_len",
    "leader_s",
    "leader_d",
    "leader_v",
    "leader_len",
    "ramp_end_s",
];

/// A vehicle of a sample: kinematics and length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Front bumper, lateral centre, speed.
    pub kin: Kinematics,
    /// Length, m.
    pub len: f64,
}

/// One time step of one interaction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// The lag vehicle.
    pub lag: Vehicle,
    /// The merging vehicle.
    pub merger: Vehicle,
    /// The lag's leader other than the merger, if any.
    pub leader: Option<Vehicle>,
    /// Where the merger's ramp ends, m.
    pub ramp_end_s: f64,
}

impl Sample {
    /// The decision model's view of this sample.
    pub fn game_state(&self) -> GameState {
        GameState {
            lag: self.lag.kin,
            merger: self.merger.kin,
            leader: self.leader.map(|l| l.kin),
            ramp_end_s: self.ramp_end_s,
        }
    }

    /// The RGLC baseline's view of this sample: bumper-to-bumper gaps.
    pub fn rglc_state(&self) -> RglcState {
        let (lag, merger) = (self.lag.kin, self.merger.kin);
        RglcState {
            lag_v: lag.v,
            merger_v: merger.v,
            lag_gap_m: merger.s - self.merger.len - lag.s,
            leader: self.leader.map(|l| LeaderGaps {
                v: l.kin.v,
                merger_gap_m: l.kin.s - l.len - merger.s,
                lag_gap_m: l.kin.s - l.len - lag.s,
            }),
            remaining_m: self.ramp_end_s - merger.s,
        }
    }
}

/// One lag-merger interaction, in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct Interaction {
    /// Its id, as in the file.
    pub id: String,
    /// Its samples, strictly increasing in time.
    pub samples: Vec<Sample>,
}

impl Interaction {
    /// Time from the first to the last sample, s.
    pub fn duration_s(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(a), Some(b)) => b.t - a.t,
            _ => 0.0,
        }
    }
}

/// A data file read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Dataset {
    /// The interactions, in order of first appearance.
    pub interactions: Vec<Interaction>,
    /// Rows dropped with `skip_invalid`.
    pub skipped_rows: usize,
}

/// Why a file was refused; every variant names the place.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file could not be read or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The CSV reader's or writer's error.
        #[source]
        source: csv::Error,
    },
    /// A header problem.
    #[error("{}:1: {message}", file.display())]
    Header {
        /// The file.
        file: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// A row problem.
    #[error("{}:{line}: column {column}: {message}", file.display())]
    Row {
        /// The file.
        file: PathBuf,
        /// 1-based line number.
        line: u64,
        /// The column's name.
        column: String,
        /// What is wrong.
        message: String,
    },
}

/// Reads a data file. With `skip_invalid`, malformed rows are dropped and
/// counted; otherwise the first one is an error naming file, line and column.
pub fn read(path: &Path, skip_invalid: bool) -> Result<Dataset, DataError> {
    let file = path.to_path_buf();
    let mut reader = csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(path)
        .map_err(|source| DataError::Io { file: file.clone(), source })?;
    let headers = reader.headers().map_err(|source| DataError::Io { file: file.clone(), source })?.clone();
    for h in headers.iter() {
        if !COLUMNS.contains(&h) {
            return Err(DataError::Header {
                file,
                message: format!("unknown column {h:?} (the columns are {})", COLUMNS.join(",")),
            });
        }
    }
    let mut index = [0usize; COLUMNS.len()];
    for (k, name) in COLUMNS.iter().enumerate() {
        index[k] = headers
            .iter()
            .position(|h| h == *name)
            .ok_or_else(|| DataError::Header { file: file.clone(), message: format!("missing column {name:?}") })?;
    }

    let mut data = Dataset::default();
    let mut by_id: HashMap<String, usize> = HashMap::new();
    for (row_no, record) in reader.records().enumerate() {
        let line = row_no as u64 + 2;
        let parsed = record
            .map_err(|source| DataError::Io { file: file.clone(), source })
            .and_then(|r| parse_row(&r, &index, &file, line));
        let parsed = parsed.and_then(|(id, sample)| {
            let previous = by_id.get(&id).and_then(|&k| data.interactions[k].samples.last());
            match previous {
                Some(p) if sample.t <= p.t => Err(DataError::Row {
                    file: file.clone(),
                    line,
                    column: "t".into(),
                    message: format!("time {} does not increase (previous {} in interaction {id:?})", sample.t, p.t),
                }),
                _ => Ok((id, sample)),
            }
        });
        match parsed {
            Ok((id, sample)) => {
                let k = *by_id.entry(id.clone()).or_insert_with(|| {
                    data.interactions.push(Interaction { id, samples: Vec::new() });
                    data.interactions.len() - 1
                });
                data.interactions[k].samples.push(sample);
            }
            Err(_) if skip_invalid => data.skipped_rows += 1,
            Err(e) => return Err(e),
        }
    }
    Ok(data)
}

/// Writes interactions in the data format (docs/CALIBRATION.md), one row per
/// sample, the leader's columns empty where there is none.
pub fn write(path: &Path, interactions: &[Interaction]) -> Result<(), DataError> {
    let err = |source| DataError::Io { file: path.into(), source };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    w.write_record(COLUMNS).map_err(err)?;
    for it in interactions {
        for s in &it.samples {
            let v = |x: &Vehicle| [x.kin.s, x.kin.d, x.kin.v, x.len].map(|f| f.to_string());
            let mut row = vec![it.id.clone(), s.t.to_string()];
            row.extend(v(&s.lag));
            row.extend(v(&s.merger));
            match &s.leader {
                Some(l) => row.extend(v(l)),
                None => row.extend(std::iter::repeat_n(String::new(), 4)),
            }
            row.push(s.ramp_end_s.to_string());
            w.write_record(&row).map_err(err)?;
        }
    }
    w.flush().map_err(|e| err(e.into()))
}

fn parse_row(
    r: &csv::StringRecord,
    index: &[usize; 15],
    file: &Path,
    line: u64,
) -> Result<(String, Sample), DataError> {
    let err =
        |column: &str, message: String| DataError::Row { file: file.into(), line, column: column.into(), message };
    let field = |k: usize| r.get(index[k]).map(str::trim);
    let id = field(0).filter(|s| !s.is_empty()).ok_or_else(|| err("interaction_id", "missing".into()))?.to_string();
    let number = |k: usize| -> Result<f64, DataError> {
        let name = COLUMNS[k];
        let text = field(k).filter(|s| !s.is_empty()).ok_or_else(|| err(name, "missing value".into()))?;
        let v: f64 = text.parse().map_err(|_| err(name, format!("{text:?} is not a number")))?;
        if !v.is_finite() {
            return Err(err(name, format!("{text:?} is not finite")));
        }
        Ok(v)
    };
    let vehicle = |base: usize| -> Result<Vehicle, DataError> {
        let len = number(base + 3)?;
        if len <= 0.0 {
            return Err(err(COLUMNS[base + 3], format!("length {len} must be > 0")));
        }
        Ok(Vehicle { kin: Kinematics { s: number(base)?, d: number(base + 1)?, v: number(base + 2)? }, len })
    };
    let leader_empty = (10..14).all(|k| field(k).is_none_or(str::is_empty));
    let leader = if leader_empty { None } else { Some(vehicle(10)?) };
    Ok((id, Sample { t: number(1)?, lag: vehicle(2)?, merger: vehicle(6)?, leader, ramp_end_s: number(14)? }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    const HEADER: &str = "interaction_id,t,lag_s,lag_d,lag_v,lag_len,merger_s,merger_d,merger_v,merger_len,leader_s,leader_d,leader_v,leader_len,ramp_end_s";

    fn file(text: &str) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(text.as_bytes()).unwrap();
        f
    }

    #[test]
    fn reads_interactions_with_and_without_leader() {
        let f = file(&format!(
            "{HEADER}\na,0.0,0,0,25,4.8,30,-3.5,22,4.8,90,0,25,4.8,300\na,0.1,2.5,0,25,4.8,32.2,-3.5,22,4.8,92.5,0,25,4.8,300\nb,0.0,0,0,20,4.8,10,-3.5,20,4.8,,,,,200\n"
        ));
        let d = read(f.path(), false).unwrap();
        assert_eq!(d.interactions.len(), 2);
        assert_eq!(d.interactions[0].samples.len(), 2);
        assert!(d.interactions[0].samples[0].leader.is_some());
        assert!(d.interactions[1].samples[0].leader.is_none());
        assert!((d.interactions[0].duration_s() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn columns_in_any_order() {
        let mut cols: Vec<&str> = HEADER.split(',').collect();
        cols.reverse();
        let values: Vec<&str> = "a,0.0,0,0,25,4.8,30,-3.5,22,4.8,90,0,25,4.8,300".split(',').rev().collect();
        let f = file(&format!("{}\n{}\n", cols.join(","), values.join(",")));
        let d = read(f.path(), false).unwrap();
        assert_eq!(d.interactions[0].samples[0].merger.kin.s, 30.0);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        for (row, column) in [
            ("a,0.0,0,0,NaN,4.8,30,-3.5,22,4.8,90,0,25,4.8,300", "lag_v"),
            ("a,0.0,0,0,25,4.8,30,-3.5,,4.8,90,0,25,4.8,300", "merger_v"),
            ("a,0.0,0,0,25,4.8,30,-3.5,22,4.8,90,0,x,4.8,300", "leader_v"),
            ("a,0.0,0,0,25,0,30,-3.5,22,4.8,90,0,25,4.8,300", "lag_len"),
            ("a,-1,0,0,25,4.8,30,-3.5,22,4.8,90,0,25,4.8,300", "t"),
        ] {
            let f = file(&format!("{HEADER}\na,0.0,0,0,25,4.8,30,-3.5,22,4.8,90,0,25,4.8,300\n{row}\n"));
            let msg = read(f.path(), false).unwrap_err().to_string();
            assert!(msg.contains(&format!("{}:3: column {column}", f.path().display())), "{msg}");
            let d = read(f.path(), true).unwrap();
            assert_eq!((d.skipped_rows, d.interactions[0].samples.len()), (1, 1));
        }
        let f = file(&format!("{HEADER},extra\n"));
        assert!(read(f.path(), false).unwrap_err().to_string().contains("unknown column \"extra\""));
        let f = file("interaction_id,t\n");
        assert!(read(f.path(), false).unwrap_err().to_string().contains("missing column"));
    }
}
