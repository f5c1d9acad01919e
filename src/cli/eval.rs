//! `mrldm model usmht | game | decide | rglc`: the models' pieces, JSON in and out.

use std::io::Read;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use serde::{Deserialize, Serialize};
use serde_json::json;

use mrldm::dynamics::IdmParams;
use mrldm::lag::nash::{equilibria, select};
use mrldm::lag::usmht::Usmht;
use mrldm::lag::{Equilibrium, Game, GameState, LagAction, MergerSpacing, MrLdm, MrLdmParams};
use mrldm::rglc::{Rglc, RglcHistory, RglcParams, RglcState};

#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Print usmht(X, c, d, r) for each X, one per line, full precision.
    Usmht(UsmhtArgs),
    /// Read {"P": [[4], [4]], "Q": [[4], [4]]} on stdin; print all equilibria and the selected one.
    Game,
    /// Read {"params": {...}, "state": {...}} on stdin; print every step of one lag decision.
    Decide,
    /// RGLC: read {"params": {...}, "state": {...}} on stdin; print its stage game and probabilities.
    Rglc,
}

#[derive(Debug, Args)]
pub struct UsmhtArgs {
    /// Curvature c (> 1).
    #[arg(long)]
    c: f64,
    /// Tail parameter d (>= 1).
    #[arg(long)]
    d: f64,
    /// Direction r: 1 or -1.
    #[arg(long, allow_negative_numbers = true)]
    r: f64,
    /// The arguments x.
    #[arg(required = true, allow_negative_numbers = true)]
    x: Vec<f64>,
}

pub fn run(cmd: EvalCommand) -> Result<()> {
    match cmd {
        EvalCommand::Usmht(args) => usmht(args),
        EvalCommand::Game => game(),
        EvalCommand::Decide => decide(),
        EvalCommand::Rglc => rglc(),
    }
}

fn usmht(args: UsmhtArgs) -> Result<()> {
    if args.r != 1.0 && args.r != -1.0 {
        bail!("--r = {}: must be 1 or -1", args.r);
    }
    let f = Usmht::new(args.c, args.d).with_context(|| format!("--c {} --d {}", args.c, args.d))?;
    if let Some(i) = args.x.iter().position(|x| x.is_nan()) {
        bail!("X[{i}] is NaN: give a number (+-inf gives the limits)");
    }
    let mut out = String::new();
    for x in &args.x {
        out += &format!("{}\n", f.eval(*x, args.r));
    }
    super::emit(&out)
}

fn read_stdin<T: for<'de> Deserialize<'de>>(what: &str) -> Result<T> {
    let mut text = String::new();
    std::io::stdin().read_to_string(&mut text).context("reading stdin")?;
    serde_json::from_str(&text).with_context(|| format!("parsing the {what} JSON on stdin"))
}

fn check_game(game: &Game) -> Result<()> {
    for (name, m) in [("P", &game.p), ("Q", &game.q)] {
        for (i, row) in m.iter().enumerate() {
            if let Some(j) = row.iter().position(|x| !x.is_finite()) {
                bail!("{name}[{i}][{j}] = {}: payoffs must be finite", row[j]);
            }
        }
    }
    Ok(())
}

#[derive(Serialize)]
struct EquilibriaOut<'a> {
    equilibria: &'a [Equilibrium],
    selected: usize,
}

fn game() -> Result<()> {
    let game: Game = read_stdin("game")?;
    check_game(&game)?;
    let eqs = equilibria(&game);
    let selected = select(&game, eqs.as_slice(), None);
    super::emit(&(serde_json::to_string_pretty(&EquilibriaOut { equilibria: eqs.as_slice(), selected })? + "\n"))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DecideInput {
    params: MrLdmParams,
    state: GameState,
    /// The merger's s0 and T in P*_Change; IDM defaults when absent.
    #[serde(default)]
    spacing: Option<MergerSpacing>,
}

fn by_action(v: &[f64; 4]) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for a in LagAction::ALL {
        m.insert(a.name().to_string(), json!(v[a.index()]));
    }
    serde_json::Value::Object(m)
}

fn decide() -> Result<()> {
    let input: DecideInput = read_stdin("decide")?;
    let model = MrLdm::new(input.params).context("params")?;
    input.state.validate().context("state")?;
    let idm = IdmParams::default();
    let spacing = input.spacing.unwrap_or(MergerSpacing { s0_m: idm.s0_m, time_headway_s: idm.time_headway_s });
    if !(spacing.s0_m.is_finite()
        && spacing.s0_m >= 0.0
        && spacing.time_headway_s.is_finite()
        && spacing.time_headway_s >= 0.0)
    {
        bail!("spacing: s0_m and time_headway_s must be finite and >= 0");
    }
    let sol = model.solve(&input.state, &spacing, None);
    let t = &sol.trace;
    let a = &t.payoffs;
    let out = json!({
        "pth": {"lag_merger": t.pth_lag_merger, "lag_leader": t.pth_lag_leader,
                "merger_leader": t.pth_merger_leader, "merger_lag": t.pth_merger_lag},
        "psi": {"lag_merger": t.psi_lag_merger, "lag_leader": t.psi_lag_leader,
                "merger_leader": t.psi_merger_leader, "merger_lag": t.psi_merger_lag},
        "dy_m": t.dy_m,
        "dx_ramp_m": t.dx_ramp_m,
        "s_lat": t.s_lat,
        "s_ramp": t.s_ramp,
        "payoffs": {
            "lag": by_action(&[a.yield_behind, a.yield_ahead, a.block, a.do_nothing]),
            "merger": {"change": a.change, "keep": a.keep},
        },
        "P": sol.game.p,
        "Q": sol.game.q,
        "equilibria": sol.equilibria.as_slice(),
        "selected": sol.selected,
        "qre": by_action(&sol.qre),
    });
    super::emit(&(serde_json::to_string_pretty(&out)? + "\n"))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RglcInput {
    #[serde(default)]
    params: RglcParams,
    state: RglcState,
}

/// One RGLC decision as a one-shot game (no accumulated payoffs): the stage
/// game, its equilibria (embedded in the 2x4 game) and the lag's
/// probabilities.
fn rglc() -> Result<()> {
    let input: RglcInput = read_stdin("rglc")?;
    let model = Rglc::new(input.params).context("params")?;
    input.state.validate().context("state")?;
    let stage = model.stage(&input.state);
    let game = stage.embed();
    let eqs = equilibria(&game);
    let selected = select(&game, eqs.as_slice(), None);
    let q = model.step(0.0, &input.state, &mut RglcHistory::default())?;
    let (yb, bk) = (LagAction::YieldBehind.index(), LagAction::Block.index());
    // Back from the 2x4 embedding to the 2x2 game.
    let two_by_two: Vec<_> = eqs.as_slice().iter().map(|e| json!({"merger": e.p, "lag": [e.q[yb], e.q[bk]]})).collect();
    let out = json!({
        "stage": {"rows": ["change", "wait"], "columns": ["yield", "block"],
                  "merger": stage.merger, "lag": stage.lag},
        "equilibria": two_by_two,
        "selected": selected,
        "probabilities": {"yield": q[LagAction::YieldBehind.index()], "block": q[LagAction::Block.index()]},
    });
    super::emit(&(serde_json::to_string_pretty(&out)? + "\n"))
}
