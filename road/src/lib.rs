//! The road, one library for the service and every host: what a road
//! description may say and why one is refused ([`check`]), which lane each
//! vehicle occupies, whom it follows and which main-lane vehicle lags which
//! merger ([`scene`]: the service's rule, the one every export and metric
//! must use), and the frame that turns centre lines into the wire's `s` and
//! `d` ([`frame`]).
//!
//! It may depend on the wire contract and an error derive only: no model,
//! no transport, no I/O. The engine builds its scene with it; the OSMP FMU
//! projects OSI lanes with it; the C kit checks a host's road with it.
//!
//! ```
//! use mrldm_road::check::{check_road, RoadError};
//! use mrldm_wire::Lane;
//!
//! let main = Lane::main(0, 0.0, 3.5);
//! let ramp = Lane::ramp(100, 0, -3.5, 3.5, 0.0, 250.0);
//! assert!(check_road(&[main, ramp]).is_ok());
//! let into_nothing = Lane::ramp(100, 7, -3.5, 3.5, 0.0, 250.0);
//! assert!(matches!(check_road(&[main, into_nothing]), Err(RoadError::NoMainLane { .. })));
//! ```

#![warn(missing_docs)]

pub mod check;
pub mod frame;
pub mod scene;

pub use check::{check_road, RoadError, SoundRoad};
pub use scene::{LaneIndex, Road, Scene};
