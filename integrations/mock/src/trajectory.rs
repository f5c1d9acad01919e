//! The mock host's trajectory file: one row per vehicle and step, written by
//! [`crate::run`] and read back by the space-time plot (`mrldm-plot`) and
//! by `mrldm data extract` through one typed row, so writer and readers
//! cannot disagree on a column.

use std::path::{Path, PathBuf};

use mrldm_wire::Decision;
use serde::{Deserialize, Serialize};

use crate::traffic::{Kind, Vehicle};

/// One vehicle at the end of one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRow {
    /// Step index, from 0.
    pub step: u64,
    /// Time at the end of the step, s.
    pub t: f64,
    /// Vehicle id.
    pub id: u64,
    /// Who drives it.
    pub kind: Kind,
    /// Lane id.
    pub lane: i32,
    /// Front-bumper position, m.
    pub s: f64,
    /// Lateral centre, m.
    pub d: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Acceleration of the step, m/s^2.
    pub a: f64,
    /// Length, m.
    pub length: f64,
    /// The lag decision in force; empty when the vehicle had none.
    pub decision: Option<Decision>,
    /// The agent status code of the last response (wire/README.md).
    pub status: u32,
    /// The merger it lagged; empty when none.
    pub merger_id: Option<u64>,
}

impl TrajectoryRow {
    /// The row of vehicle `v` at the end of step `step` (time `t`).
    pub fn of(step: u64, t: f64, v: &Vehicle) -> Self {
        Self {
            step,
            t,
            id: v.id,
            kind: v.kind,
            lane: v.lane,
            s: v.s,
            d: v.d,
            v: v.v,
            a: v.a,
            length: v.length,
            decision: Decision::try_from(v.decision).ok().filter(|d| *d != Decision::None),
            status: v.status,
            merger_id: (v.merger_id != mrldm_wire::NO_MERGER).then_some(v.merger_id),
        }
    }
}

/// Why a trajectory file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct TrajectoryError {
    /// The file.
    pub path: PathBuf,
    /// The CSV reader's or writer's error (it names the line).
    #[source]
    pub source: csv::Error,
}

/// Writes trajectory rows with a header.
pub struct TrajectoryWriter {
    writer: csv::Writer<std::fs::File>,
    path: PathBuf,
}

impl TrajectoryWriter {
    /// Creates (or truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, TrajectoryError> {
        let writer = csv::Writer::from_path(path).map_err(|source| TrajectoryError { path: path.into(), source })?;
        Ok(Self { writer, path: path.into() })
    }

    /// Appends one row.
    pub fn write(&mut self, row: &TrajectoryRow) -> Result<(), TrajectoryError> {
        self.writer.serialize(row).map_err(|source| TrajectoryError { path: self.path.clone(), source })
    }

    /// Flushes what is buffered.
    pub fn flush(&mut self) -> Result<(), TrajectoryError> {
        self.writer.flush().map_err(|e| TrajectoryError { path: self.path.clone(), source: e.into() })
    }
}

/// Reads every row of a trajectory file.
pub fn read(path: &Path) -> Result<Vec<TrajectoryRow>, TrajectoryError> {
    let err = |source| TrajectoryError { path: path.into(), source };
    let mut reader = csv::Reader::from_path(path).map_err(err)?;
    reader.deserialize().collect::<Result<_, _>>().map_err(err)
}
