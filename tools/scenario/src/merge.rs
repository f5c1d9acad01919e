//! One lag, one merger and an optional leader on an on-ramp merge: the scene
//! of the paper's Figure 4.
//!
//! The lag runs MR-LDM and executes its decisions with MR-IDM; the merger is
//! driven by the one merging driver of the dynamics
//! ([`mrldm_model::dynamics::merger`]: gap acceptance, urgency near the end
//! of the ramp, a smooth lateral motion); the leader drives at constant
//! speed.
//! A run ends when the merger has completed its lane change, or at the
//! scene's duration.

use serde::{Deserialize, Serialize};

use mrldm_model::dynamics::idm::{integrate, IdmParams};
use mrldm_model::dynamics::{
    lateral_progress, Body, ExecutionState, FollowingInput, GapAcceptance, LeaderGap, MergerDriver, MergerSituation,
    MergerView, Urgency,
};
use mrldm_model::lag::{GameState, Kinematics, LagAction, LagDecision, MergerSpacing};
use mrldm_model::profile::{Profile, ProfileError};

/// The agents of the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Agent {
    /// The main-lane lag vehicle, controlled by MR-LDM + MR-IDM.
    Lag,
    /// The merging vehicle, driven by the scene (the host's role).
    Merger,
    /// The main-lane vehicle ahead of the lag.
    Leader,
}

impl Agent {
    /// The name used in CSV files.
    pub fn name(self) -> &'static str {
        match self {
            Agent::Lag => "lag",
            Agent::Merger => "merger",
            Agent::Leader => "leader",
        }
    }
}

/// Initial position and speed of a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Start {
    /// Front-bumper position, m.
    pub s: f64,
    /// Speed, m/s.
    pub v: f64,
}

/// The scene: road, vehicles and the merger's driving.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MergeScene {
    /// Step, s.
    pub dt_s: f64,
    /// Longest run, s.
    pub duration_s: f64,
    /// Lane width, m; the main lane's centre is at d = 0, the ramp's at `-lane_width_m`.
    pub lane_width_m: f64,
    /// Length of every vehicle, m.
    pub vehicle_length_m: f64,
    /// Width of every vehicle, m.
    pub vehicle_width_m: f64,
    /// The lag's start.
    pub lag: Start,
    /// The merger's start (on the ramp).
    pub merger: Start,
    /// The leader's start, if there is one.
    pub leader: Option<Start>,
    /// Where the merger may begin its lane change, m.
    pub gore_s: f64,
    /// Where the ramp ends, m.
    pub ramp_end_s: f64,
    /// Duration of the merger's lateral motion, s.
    pub lane_change_s: f64,
    /// Largest deceleration the merger's gap acceptance imposes on itself or
    /// on its new follower, m/s^2.
    pub safe_decel_mps2: f64,
    /// The merger's IDM parameters.
    pub merger_idm: IdmParams,
}

impl Default for MergeScene {
    /// The Figure 4 scene: the merger 51 m ahead of the lag, slower, with the
    /// main-lane leader 60 m ahead of the merger.
    fn default() -> Self {
        Self {
            dt_s: 0.1,
            duration_s: 20.0,
            lane_width_m: 3.5,
            vehicle_length_m: 4.8,
            vehicle_width_m: 1.9,
            lag: Start { s: 0.0, v: 25.0 },
            merger: Start { s: 51.0, v: 20.0 },
            leader: Some(Start { s: 111.0, v: 25.0 }),
            gore_s: 100.0,
            ramp_end_s: 330.0,
            lane_change_s: 3.0,
            safe_decel_mps2: 3.0,
            merger_idm: IdmParams { v0_mps: 25.0, ..IdmParams::default() },
        }
    }
}

/// One vehicle at one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// Which vehicle.
    pub agent: Agent,
    /// Front-bumper position, m.
    pub s: f64,
    /// Lateral offset, m.
    pub d: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Acceleration applied over the following step, m/s^2.
    pub a: f64,
    /// The lag's decision in force (lag rows only).
    pub decision: Option<LagAction>,
    /// The lag's QRE probabilities (lag rows only).
    pub probabilities: Option<[f64; 4]>,
}

impl Sample {
    /// `vehicle` at `t`, with no decision.
    fn of(t: f64, agent: Agent, vehicle: Vehicle, a: f64) -> Self {
        Sample { t, agent, s: vehicle.s, d: vehicle.d, v: vehicle.v, a, decision: None, probabilities: None }
    }
}

/// The outcome of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Every vehicle at every step, in time order.
    pub samples: Vec<Sample>,
    /// Steps with two vehicles overlapping in a lane.
    pub collisions: usize,
    /// Time the merger completed its lane change, if it did.
    pub merged_at_s: Option<f64>,
}

impl Run {
    /// The lag's most frequent decision (ties: the earlier in column order).
    pub fn mode_decision(&self) -> Option<LagAction> {
        let mut counts = [0usize; 4];
        for s in &self.samples {
            if let Some(d) = s.decision {
                counts[d.index()] += 1;
            }
        }
        let best = mrldm_model::lag::most_frequent(LagAction::ALL, |a| counts[a.index()])?;
        (counts[best.index()] > 0).then_some(best)
    }

    /// The lag's samples.
    pub fn lag(&self) -> impl Iterator<Item = &Sample> {
        self.samples.iter().filter(|s| s.agent == Agent::Lag)
    }
}

#[derive(Debug, Clone, Copy)]
struct Vehicle {
    s: f64,
    d: f64,
    v: f64,
}

impl Vehicle {
    fn kin(&self) -> Kinematics {
        Kinematics { s: self.s, d: self.d, v: self.v }
    }
}

/// Why a scene could not run.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The lag's profile was refused.
    #[error(transparent)]
    Profile(#[from] ProfileError),
    /// The lag's state became invalid (a bug in the scene, reported).
    #[error(transparent)]
    Model(#[from] mrldm_model::lag::ModelError),
    /// The merger's parameters were refused.
    #[error("merger_idm: {0}")]
    Dynamics(#[from] mrldm_model::dynamics::DynamicsError),
    /// The scene itself is impossible.
    #[error("scene: {0}")]
    Scene(&'static str),
}

impl MergeScene {
    fn validate(&self) -> Result<(), SceneError> {
        let ok = |b: bool, msg| if b { Ok(()) } else { Err(SceneError::Scene(msg)) };
        ok(self.dt_s > 0.0 && self.dt_s <= 1.0, "dt_s must be in (0, 1] s")?;
        ok(self.duration_s > 0.0 && self.duration_s <= 3600.0, "duration_s must be in (0, 3600] s")?;
        ok(self.lane_width_m > 0.0 && self.vehicle_length_m > 0.0, "lane and vehicle sizes must be > 0")?;
        ok(
            self.vehicle_width_m > 0.0 && self.vehicle_width_m < self.lane_width_m,
            "vehicle_width_m must be in (0, lane_width_m)",
        )?;
        ok(self.lane_change_s > 0.0 && self.safe_decel_mps2 > 0.0, "lane_change_s and safe_decel_mps2 must be > 0")?;
        ok(self.gore_s < self.ramp_end_s, "gore_s must be before ramp_end_s")?;
        let starts = [Some(self.lag), Some(self.merger), self.leader];
        ok(
            starts.iter().flatten().all(|s| s.s.is_finite() && s.v.is_finite() && s.v >= 0.0),
            "starts must be finite with v >= 0",
        )?;
        self.merger_idm.validate()?;
        Ok(())
    }

    /// A vehicle's extent in this scene (all vehicles share length and width).
    fn body(&self, v: Vehicle) -> Body {
        Body { s_m: v.s, d_m: v.d, v_mps: v.v, length_m: self.vehicle_length_m, width_m: self.vehicle_width_m }
    }

    /// What the lag follows: the game leader, or the merger once it is in
    /// the lane ahead and nearer.
    fn lag_input(&self, lag: Body, merger: Body, leader: Option<Body>, merger_in_lane: bool) -> FollowingInput {
        let game_leader_gap = leader.map(|l| lag.gap_to(&l));
        let merger_gap = lag.gap_to(&merger);
        let merger_ahead = merger.s_m > lag.s_m;
        let near_leader = match (merger_in_lane && merger_ahead, game_leader_gap) {
            (true, Some(l)) if l.gap_m < merger_gap.gap_m => Some(l),
            (true, _) => Some(merger_gap),
            (false, l) => l,
        };
        let view = MergerView::of(&lag, &merger, self.ramp_end_s, leader.as_ref());
        FollowingInput { v_mps: lag.v_mps, leader: near_leader, merger: Some(view) }
    }

    /// What the merger sees of the main lane: the vehicles ahead of and
    /// behind it there.
    fn merger_situation(&self, merger: Body, lag: Body, leader: Option<Body>) -> MergerSituation {
        let main_lane = [Some(lag), leader];
        let lead = main_lane.iter().flatten().filter(|v| v.s_m > merger.s_m).min_by(|a, b| a.s_m.total_cmp(&b.s_m));
        let follower =
            main_lane.iter().flatten().filter(|v| v.s_m <= merger.s_m).max_by(|a, b| a.s_m.total_cmp(&b.s_m));
        let behind_lead = lead.map(|l| merger.gap_to(l));
        MergerSituation {
            v_mps: merger.v_mps,
            to_ramp_end_m: self.ramp_end_s - merger.s_m,
            past_gore: merger.s_m >= self.gore_s,
            main_lead: behind_lead,
            main_follower: follower.map(|f| LeaderGap::new(f.gap_to(&merger).gap_m, f.v_mps)),
            // No vehicle on the ramp: it keeps behind the main lane's
            // vehicle ahead until it has merged.
            ramp_lead: behind_lead,
        }
    }

    /// Runs the scene for one lag profile and seed.
    pub fn run(&self, profile: &Profile, seed: u64) -> Result<Run, SceneError> {
        self.validate()?;
        let (model, executor) = profile.prepare()?;
        let spacing = MergerSpacing { s0_m: self.merger_idm.s0_m, time_headway_s: self.merger_idm.time_headway_s };
        let driver = MergerDriver {
            idm: self.merger_idm,
            gap_rule: GapAcceptance {
                merger: self.merger_idm,
                follower: executor.mr_idm.idm,
                safe_decel_mps2: self.safe_decel_mps2,
            },
            urgency: Urgency::default(),
        };
        let (d_main, d_ramp) = (0.0, -self.lane_width_m);

        let mut lag = Vehicle { s: self.lag.s, d: d_main, v: self.lag.v };
        let mut merger = Vehicle { s: self.merger.s, d: d_ramp, v: self.merger.v };
        let mut leader = self.leader.map(|l| Vehicle { s: l.s, d: d_main, v: l.v });
        let mut decision = LagDecision::new(seed, 1);
        let mut exec_state = ExecutionState::default();
        let mut lane_change_started: Option<f64> = None;
        let mut run = Run { samples: Vec::new(), collisions: 0, merged_at_s: None };

        let steps = (self.duration_s / self.dt_s).round() as usize;
        for step in 0..=steps {
            let t = step as f64 * self.dt_s;
            // The merger occupies the main lane once it overlaps it laterally.
            let merger_in_lane = (merger.d - d_main).abs() < self.vehicle_width_m;

            // --- the lag: decide, then execute ---
            let state = GameState {
                lag: lag.kin(),
                merger: merger.kin(),
                leader: leader.map(|l| l.kin()),
                ramp_end_s: self.ramp_end_s,
            };
            let step_out = decision.step(&model, &state, &spacing, self.dt_s)?;
            let (lag_b, merger_b, leader_b) = (self.body(lag), self.body(merger), leader.map(|l| self.body(l)));
            let input = self.lag_input(lag_b, merger_b, leader_b, merger_in_lane);
            let a_lag = executor.acceleration(&mut exec_state, step_out.action, &input);

            // --- the merger: gap acceptance, lateral motion, IDM ---
            let situation = self.merger_situation(merger_b, lag_b, leader_b);
            if lane_change_started.is_none() && driver.takes_gap(&situation) {
                lane_change_started = Some(t);
            }
            let a_merger = match lane_change_started {
                Some(_) => driver.changing(&situation),
                None => driver.on_ramp(&situation, self.merger_idm.v0_mps),
            };
            let a_leader = 0.0;

            // --- record, check, integrate ---
            run.samples.push(Sample {
                decision: Some(step_out.action),
                probabilities: Some(step_out.probabilities),
                ..Sample::of(t, Agent::Lag, lag, a_lag)
            });
            run.samples.push(Sample::of(t, Agent::Merger, merger, a_merger));
            if let Some(l) = leader {
                run.samples.push(Sample::of(t, Agent::Leader, l, a_leader));
            }
            let pairs = [Some((lag_b, merger_b)), leader_b.map(|l| (lag_b, l)), leader_b.map(|l| (merger_b, l))];
            run.collisions += pairs.iter().flatten().filter(|(a, b)| a.overlaps(b)).count();
            if let Some(t0) = lane_change_started {
                if t - t0 >= self.lane_change_s {
                    run.merged_at_s = Some(t);
                    break;
                }
            }

            (lag.s, lag.v) = integrate(lag.s, lag.v, a_lag, self.dt_s);
            (merger.s, merger.v) = integrate(merger.s, merger.v, a_merger, self.dt_s);
            if let Some(l) = leader.as_mut() {
                (l.s, l.v) = integrate(l.s, l.v, a_leader, self.dt_s);
            }
            if let Some(t0) = lane_change_started {
                merger.d = d_ramp + (d_main - d_ramp) * lateral_progress(t + self.dt_s - t0, self.lane_change_s);
            }
        }
        Ok(run)
    }
}
