//! Lag-merger interactions from a mock-host trajectory CSV, in the data
//! format of [`crate::calibrate::data`], so that synthetic runs and real
//! datasets go through one path.

use std::collections::BTreeMap;
use std::path::Path;

use crate::calibrate::data::{Interaction, Sample, Vehicle};
use crate::model::Kinematics;

/// Why extraction failed.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct ExtractError {
    /// The file.
    pub file: String,
    /// What went wrong.
    pub message: String,
}

#[derive(Debug, Clone)]
struct Row {
    id: u64,
    lane: i32,
    veh: Vehicle,
    merger: Option<u64>,
}

/// Reads a `mrldm mock-host --csv` file and returns one interaction per
/// (lag, merger) pair, for the steps in which the service reported that lag
/// reacting to that merger. The leader is the nearest vehicle ahead of the
/// lag in its lane other than the merger (docs/MODEL.md section 4); `ramp_end_s` is the
/// mock road's.
pub fn from_mock_host(path: &Path, ramp_end_s: f64) -> Result<Vec<Interaction>, ExtractError> {
    let file = path.display().to_string();
    let err = |m: String| ExtractError { file: file.clone(), message: m };
    let mut reader = csv::Reader::from_path(path).map_err(|e| err(e.to_string()))?;
    let headers = reader.headers().map_err(|e| err(e.to_string()))?.clone();
    let col = |name: &str| headers.iter().position(|h| h == name).ok_or_else(|| err(format!("no column {name:?}")));
    let (ct, cid, clane, cs, cd, cv, clen, cm) =
        (col("t")?, col("id")?, col("lane")?, col("s")?, col("d")?, col("v")?, col("length")?, col("merger_id")?);
    let mut steps: BTreeMap<u64, (f64, Vec<Row>)> = BTreeMap::new();
    let cstep = col("step")?;
    for (k, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| err(e.to_string()))?;
        let line = k + 2;
        let num =
            |c: usize| rec[c].parse::<f64>().map_err(|_| err(format!("line {line}: {:?} is not a number", &rec[c])));
        let step: u64 = rec[cstep].parse().map_err(|_| err(format!("line {line}: bad step")))?;
        let row = Row {
            id: rec[cid].parse().map_err(|_| err(format!("line {line}: bad id")))?,
            lane: rec[clane].parse().map_err(|_| err(format!("line {line}: bad lane")))?,
            veh: Vehicle { kin: Kinematics { s: num(cs)?, d: num(cd)?, v: num(cv)? }, len: num(clen)? },
            merger: rec[cm].parse().ok(),
        };
        let t = num(ct)?;
        steps.entry(step).or_insert_with(|| (t, Vec::new())).1.push(row);
    }
    let mut out: BTreeMap<(u64, u64), Interaction> = BTreeMap::new();
    for (t, rows) in steps.values() {
        for lag in rows.iter().filter(|r| r.merger.is_some()) {
            let m_id = lag.merger.expect("filtered");
            let Some(merger) = rows.iter().find(|r| r.id == m_id) else { continue };
            let leader = rows
                .iter()
                .filter(|r| r.lane == lag.lane && r.id != lag.id && r.id != m_id && r.veh.kin.s > lag.veh.kin.s)
                .min_by(|a, b| a.veh.kin.s.total_cmp(&b.veh.kin.s))
                .map(|r| r.veh);
            let it = out
                .entry((lag.id, m_id))
                .or_insert_with(|| Interaction { id: format!("{}-{}", lag.id, m_id), samples: Vec::new() });
            it.samples.push(Sample { t: *t, lag: lag.veh, merger: merger.veh, leader, ramp_end_s });
        }
    }
    Ok(out.into_values().collect())
}

/// Writes interactions in the data format (docs/DATA.md).
pub fn write(path: &Path, interactions: &[Interaction]) -> Result<(), ExtractError> {
    let err = |m: String| ExtractError { file: path.display().to_string(), message: m };
    let mut w = csv::Writer::from_path(path).map_err(|e| err(e.to_string()))?;
    w.write_record(crate::calibrate::data::COLUMNS).map_err(|e| err(e.to_string()))?;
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
            w.write_record(&row).map_err(|e| err(e.to_string()))?;
        }
    }
    w.flush().map_err(|e| err(e.to_string()))
}
