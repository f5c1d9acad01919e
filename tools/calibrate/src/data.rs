//! Lag-merger interaction data (docs/CALIBRATION.md): reading and validating the CSV.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use mrldm_model::lag::{GameState, Kinematics};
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

/// One vehicle at one step of a run, simulated or recorded: what turning
/// a trajectory into interactions needs ([`from_tracks`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Step index: points of one step share it.
    pub step: u64,
    /// Time of the step, s.
    pub t: f64,
    /// Vehicle id.
    pub id: u64,
    /// Lane id.
    pub lane: i32,
    /// Position, speed and length.
    pub vehicle: Vehicle,
    /// The merger this vehicle is the lag of at this step; `None` when none.
    pub merger_id: Option<u64>,
}

/// The lag-merger interactions of a trajectory: one interaction per (lag,
/// merger) pair, with the steps in which the lag was that merger's lag.
/// The leader is the nearest vehicle ahead of the lag in its lane other than
/// the merger (docs/MODEL.md section 4); `ramp_end_s` is the road's.
/// Interactions come out ordered by (lag id, merger id).
pub fn from_tracks(points: impl IntoIterator<Item = TrackPoint>, ramp_end_s: f64) -> Vec<Interaction> {
    let mut steps: BTreeMap<u64, Vec<TrackPoint>> = BTreeMap::new();
    for point in points {
        steps.entry(point.step).or_default().push(point);
    }
    let mut out: BTreeMap<(u64, u64), Interaction> = BTreeMap::new();
    for points in steps.values() {
        for (lag, m_id) in points.iter().filter_map(|p| Some((p, p.merger_id?))) {
            let Some(merger) = points.iter().find(|p| p.id == m_id) else { continue };
            let leader = points
                .iter()
                .filter(|p| p.lane == lag.lane && p.id != lag.id && p.id != m_id && p.vehicle.kin.s > lag.vehicle.kin.s)
                .min_by(|a, b| a.vehicle.kin.s.total_cmp(&b.vehicle.kin.s))
                .map(|p| p.vehicle);
            let it = out
                .entry((lag.id, m_id))
                .or_insert_with(|| Interaction { id: format!("{}-{}", lag.id, m_id), samples: Vec::new() });
            it.samples.push(Sample { t: lag.t, lag: lag.vehicle, merger: merger.vehicle, leader, ramp_end_s });
        }
    }
    out.into_values().collect()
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
    fn tracks_become_one_interaction_per_lag_and_merger_with_the_nearest_leader() {
        let point = |step: u64, id: u64, lane: i32, s: f64, merger_id: Option<u64>| TrackPoint {
            step,
            t: step as f64 * 0.1,
            id,
            lane,
            vehicle: Vehicle { kin: Kinematics { s, d: lane as f64 * 3.5, v: 20.0 }, len: 4.8 },
            merger_id,
        };
        let mut points = Vec::new();
        for step in 0..3 {
            let ds = step as f64 * 2.0;
            // Lag 1 behind merger 9 (on the ramp); 3 and 4 ahead in its lane,
            // 5 behind it, 6 ahead but in another lane.
            points.push(point(step, 1, 0, 10.0 + ds, Some(9)));
            points.push(point(step, 9, -1, 20.0 + ds, None));
            points.push(point(step, 4, 0, 80.0 + ds, None));
            points.push(point(step, 3, 0, 50.0 + ds, None));
            points.push(point(step, 5, 0, 0.0 + ds, None));
            points.push(point(step, 6, 1, 30.0 + ds, None));
        }
        // At step 2 vehicle 5 becomes the lag of merger 9 too, and a lag
        // whose merger is not in the step is skipped.
        points.iter_mut().filter(|p| p.step == 2 && p.id == 5).for_each(|p| p.merger_id = Some(9));
        points.push(point(1, 7, 0, 5.0, Some(42)));
        let out = from_tracks(points, 300.0);
        let ids: Vec<&str> = out.iter().map(|i| i.id.as_str()).collect();
        assert_eq!(ids, ["1-9", "5-9"]);
        assert_eq!(out[0].samples.len(), 3);
        assert_eq!(out[1].samples.len(), 1);
        for sample in &out[0].samples {
            assert_eq!(sample.leader.map(|l| l.kin.s - sample.lag.kin.s), Some(40.0), "the nearest ahead in the lane");
            assert_eq!(sample.merger.kin.s - sample.lag.kin.s, 10.0);
            assert_eq!(sample.ramp_end_s, 300.0);
        }
        assert_eq!(out[1].samples[0].t, 0.2);
        assert_eq!(out[1].samples[0].leader.map(|l| l.kin.s), Some(14.0), "the lag 1 is 5's leader");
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
