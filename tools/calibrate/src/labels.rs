//! Ground-truth behaviour labels from trajectories (paper, Section III-B):
//! the lag's time gap to its leader, smoothed with a 2-second
//! Savitzky-Golay filter, cut into epochs by its rate and total change.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::data::Interaction;
use mrldm_model::lag::pth::SPEED_FLOOR_MPS;
use mrldm_model::lag::LagAction;

/// Length of the smoothing window, s.
pub const SMOOTHING_WINDOW_S: f64 = 2.0;
/// Polynomial order of the Savitzky-Golay fit (the paper does not say; 2
/// keeps a gap's curvature over 2 s and rejects its noise).
pub const SMOOTHING_ORDER: usize = 2;
/// Smallest mean rate of change that counts as opening or closing, s/s.
pub const RATE_THRESHOLD: f64 = 0.08;
/// Smallest total change of an epoch that counts, s.
pub const TOTAL_CHANGE_THRESHOLD: f64 = 1.0;
/// Interactions shorter than this are dropped, s.
pub const MIN_DURATION_S: f64 = 3.0;

/// A behaviour label, as the paper's ground truth can tell them apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Label {
    /// A stable time gap.
    DoNothing,
    /// The gap opened: the lag let the merger in ahead.
    YieldBehind,
    /// The gap closed: yield ahead or block, not separable longitudinally.
    GapClosing,
}

impl Label {
    /// Every label, in file order.
    pub const ALL: [Label; 3] = [Label::DoNothing, Label::YieldBehind, Label::GapClosing];

    /// The name in label files.
    pub fn name(self) -> &'static str {
        match self {
            Label::DoNothing => "do_nothing",
            Label::YieldBehind => "yield_behind",
            Label::GapClosing => "gap_closing",
        }
    }

    /// Parses a name of [`Label::name`].
    pub fn parse(s: &str) -> Option<Label> {
        Label::ALL.into_iter().find(|l| l.name() == s)
    }

    /// The label a lag's decision should leave in its trajectory: yield ahead
    /// and block both close the gap (the objective scores them together).
    pub fn of_decision(action: LagAction) -> Label {
        match action {
            LagAction::DoNothing => Label::DoNothing,
            LagAction::YieldBehind => Label::YieldBehind,
            LagAction::YieldAhead | LagAction::Block => Label::GapClosing,
        }
    }
}

/// Savitzky-Golay smoothing coefficients for a centred window of `window`
/// (odd) points and polynomial order `order`: the first row of the
/// least-squares pseudo-inverse of the window's Vandermonde matrix.
pub fn savgol_coefficients(window: usize, order: usize) -> Vec<f64> {
    fit_row(window, order, (window / 2) as f64)
}

/// The row of the pseudo-inverse that evaluates the least-squares
/// polynomial through `window` points at position `at` (0-based).
///
/// With the window's Vandermonde matrix `A` (`a_ij = (i - at)^j`), the row
/// is `e0^T (A^T A)^-1 A^T`; `A^T A` is symmetric, so it is `x^T A^T` with
/// `x` solving `(A^T A) x = e0`. `A^T A` is at most (order+1) square.
fn fit_row(window: usize, order: usize, at: f64) -> Vec<f64> {
    let n = order + 1;
    let a = |i: usize, j: usize| (i as f64 - at).powi(j as i32);
    // The normal equations, augmented with e0.
    let mut m: Vec<Vec<f64>> = (0..n)
        .map(|r| {
            let mut row: Vec<f64> = (0..n).map(|c| (0..window).map(|i| a(i, r) * a(i, c)).sum()).collect();
            row.push(if r == 0 { 1.0 } else { 0.0 });
            row
        })
        .collect();
    // Gauss-Jordan elimination with partial pivoting; a Vandermonde matrix
    // with window > order has full rank, so every pivot is non-zero.
    for col in 0..n {
        let pivot = (col..n).max_by(|&p, &q| m[p][col].abs().total_cmp(&m[q][col].abs())).unwrap_or(col);
        m.swap(col, pivot);
        let d = m[col][col];
        m[col].iter_mut().for_each(|v| *v /= d);
        let pivot_row = m[col].clone();
        for (r, row) in m.iter_mut().enumerate() {
            if r != col {
                let f = row[col];
                row.iter_mut().zip(&pivot_row).for_each(|(v, p)| *v -= f * p);
            }
        }
    }
    let x: Vec<f64> = m.iter().map(|row| row[n]).collect();
    (0..window).map(|i| (0..n).map(|j| x[j] * a(i, j)).sum()).collect()
}

/// `scipy.signal.savgol_filter(y, window, order)` with its default
/// `mode='interp'`: the centred filter inside, and at each end the
/// polynomial fitted to the first (last) `window` points evaluated there.
/// A series shorter than the window is smoothed with the largest odd window
/// that fits (and returned as is if no window longer than `order` fits).
pub fn savgol(y: &[f64], window: usize, order: usize) -> Vec<f64> {
    let mut w = window.min(y.len());
    if w % 2 == 0 {
        w = w.saturating_sub(1);
    }
    if w <= order {
        return y.to_vec();
    }
    let half = w / 2;
    let center = savgol_coefficients(w, order);
    let mut out = vec![0.0; y.len()];
    for i in half..y.len() - half {
        out[i] = center.iter().zip(&y[i - half..=i + half]).map(|(c, v)| c * v).sum();
    }
    let n = y.len();
    for k in 0..half {
        let dot = |row: Vec<f64>, ys: &[f64]| row.iter().zip(ys).map(|(c, v)| c * v).sum::<f64>();
        out[k] = dot(fit_row(w, order, k as f64), &y[..w]);
        out[n - 1 - k] = dot(fit_row(w, order, (w - 1 - k) as f64), &y[n - w..]);
    }
    out
}

/// The lag's time gap to its leader at each sample: the leader's rear minus
/// the lag's front over the lag's speed (floored), s; `None` without a leader.
pub fn time_gaps(interaction: &Interaction) -> Vec<Option<f64>> {
    interaction
        .samples
        .iter()
        .map(|s| s.leader.map(|l| (l.kin.s - l.len - s.lag.kin.s) / s.lag.kin.v.max(SPEED_FLOOR_MPS)))
        .collect()
}

/// Labels every sample of an interaction, or `None` when it is shorter than
/// [`MIN_DURATION_S`] or has samples without a leader (no time gap).
///
/// Epochs (docs/CALIBRATION.md): the smoothed gap's rate of change is classed at
/// each sample as opening (> +0.08 s/s), closing (< -0.08 s/s) or stable;
/// maximal runs of one class are epochs. An opening or closing epoch whose
/// total change is at least 1.0 s is `yield_behind` or `gap_closing`; every
/// other sample is `do_nothing`.
pub fn label(interaction: &Interaction) -> Option<Vec<Label>> {
    if interaction.duration_s() < MIN_DURATION_S || interaction.samples.len() < 3 {
        return None;
    }
    let gaps: Option<Vec<f64>> = time_gaps(interaction).into_iter().collect();
    let gaps = gaps?;
    let t: Vec<f64> = interaction.samples.iter().map(|s| s.t).collect();
    let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    let mut window = (SMOOTHING_WINDOW_S / dt).round() as usize;
    if window % 2 == 0 {
        window += 1;
    }
    let smooth = savgol(&gaps, window.max(SMOOTHING_ORDER + 2), SMOOTHING_ORDER);
    let n = smooth.len();
    // Rate by central differences (one-sided at the ends).
    let rate: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (smooth[b] - smooth[a]) / (t[b] - t[a])
        })
        .collect();
    let class = |r: f64| {
        if r > RATE_THRESHOLD {
            1
        } else if r < -RATE_THRESHOLD {
            -1
        } else {
            0
        }
    };
    let mut labels = vec![Label::DoNothing; n];
    let mut start = 0;
    while start < n {
        let c = class(rate[start]);
        let mut end = start;
        while end + 1 < n && class(rate[end + 1]) == c {
            end += 1;
        }
        // The change over the epoch, from the sample before it to its last.
        let total = smooth[end] - smooth[start.saturating_sub(1)];
        let label = match c {
            1 if total >= TOTAL_CHANGE_THRESHOLD => Label::YieldBehind,
            -1 if -total >= TOTAL_CHANGE_THRESHOLD => Label::GapClosing,
            _ => Label::DoNothing,
        };
        labels[start..=end].fill(label);
        start = end + 1;
    }
    Some(labels)
}

/// The labels of synthetic data against the decisions that generated it:
/// how much of each decision the labels can see.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Agreement {
    /// (decision, label) -> samples; `None`: before the lag's first decision.
    cells: BTreeMap<(Option<LagAction>, Label), usize>,
}

impl Agreement {
    /// Counts one sample.
    pub fn add(&mut self, decision: Option<LagAction>, label: Label) {
        *self.cells.entry((decision, label)).or_default() += 1;
    }

    /// Samples of `decision` labelled `label`.
    pub fn count(&self, decision: Option<LagAction>, label: Label) -> usize {
        self.cells.get(&(decision, label)).copied().unwrap_or(0)
    }

    /// Samples of `decision`, and those of them labelled as the decision
    /// should leave ([`Label::of_decision`]).
    pub fn of(&self, decision: LagAction) -> (usize, usize) {
        let all = Label::ALL.iter().map(|l| self.count(Some(decision), *l)).sum();
        (all, self.count(Some(decision), Label::of_decision(decision)))
    }

    /// The share of `decision`'s samples that carry its label, `None`
    /// without samples.
    pub fn share(&self, decision: LagAction) -> Option<f64> {
        let (all, agree) = self.of(decision);
        (all > 0).then(|| agree as f64 / all as f64)
    }

    /// All decided samples, and those that carry their decision's label.
    pub fn total(&self) -> (usize, usize) {
        LagAction::ALL.iter().map(|d| self.of(*d)).fold((0, 0), |(a, b), (c, d)| (a + c, b + d))
    }

    /// Samples per cell, each decision's share, and the overall share.
    pub fn table(&self) -> String {
        let mut t = format!("labels against the generating decisions (samples):\n  {:<12}", "decision");
        for l in Label::ALL {
            t += &format!(" {:>12}", l.name());
        }
        t += "   its label\n";
        for d in LagAction::ALL {
            let (all, agree) = self.of(d);
            if all == 0 {
                continue;
            }
            t += &format!("  {:<12}", d.name());
            for l in Label::ALL {
                t += &format!(" {:>12}", self.count(Some(d), l));
            }
            t += &format!(" {:>10.1} %\n", 100.0 * agree as f64 / all as f64);
        }
        let (all, agree) = self.total();
        let share = if all > 0 { 100.0 * agree as f64 / all as f64 } else { 0.0 };
        t + &format!(
            "  {share:.1} % of {all} decided samples carry their decision's label (yield ahead and block: gap_closing)\n"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Sample, Vehicle};
    use mrldm_model::lag::Kinematics;

    #[test]
    fn matches_scipy() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/savgol.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        for case in v["cases"].as_array().unwrap() {
            let f = |k: &str| case[k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<_>>();
            let (w, p) = (case["window"].as_u64().unwrap() as usize, case["polyorder"].as_u64().unwrap() as usize);
            let got = savgol(&f("input"), w, p);
            for (i, (a, b)) in got.iter().zip(f("output")).enumerate() {
                assert!((a - b).abs() < 1e-9, "window {w} order {p} at {i}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn coefficients_reproduce_polynomials_and_sum_to_one() {
        let c = savgol_coefficients(7, 2);
        assert!((c.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let y: Vec<f64> = (0..30).map(|i| 0.3 * (i as f64).powi(2) - 2.0 * i as f64 + 5.0).collect();
        for (a, b) in savgol(&y, 7, 2).iter().zip(&y) {
            assert!((a - b).abs() < 1e-8);
        }
    }

    /// An interaction whose lag-leader time gap follows `gap(t)` at 10 Hz.
    fn interaction(seconds: f64, gap: impl Fn(f64) -> f64) -> Interaction {
        let v = 20.0;
        let samples = (0..=(seconds * 10.0) as usize)
            .map(|k| {
                let t = k as f64 * 0.1;
                let lag = Vehicle { kin: Kinematics { s: v * t, d: 0.0, v }, len: 4.8 };
                let leader_s = lag.kin.s + 4.8 + gap(t) * v;
                Sample {
                    t,
                    lag,
                    merger: Vehicle { kin: Kinematics { s: lag.kin.s + 10.0, d: -3.5, v }, len: 4.8 },
                    leader: Some(Vehicle { kin: Kinematics { s: leader_s, d: 0.0, v }, len: 4.8 }),
                    ramp_end_s: 500.0,
                }
            })
            .collect();
        Interaction { id: "x".into(), samples }
    }

    fn mode(labels: &[Label]) -> Label {
        let count = |l| labels.iter().filter(|x| **x == l).count();
        [Label::DoNothing, Label::YieldBehind, Label::GapClosing].into_iter().max_by_key(|l| count(*l)).unwrap()
    }

    #[test]
    fn hand_built_gap_profiles_get_their_labels() {
        // Stable 2 s gap.
        assert!(label(&interaction(8.0, |_| 2.0)).unwrap().iter().all(|l| *l == Label::DoNothing));
        // Opening 0.3 s/s for 6 s: +1.8 s.
        let opening = label(&interaction(8.0, |t| 1.5 + 0.3 * (t - 1.0).clamp(0.0, 6.0))).unwrap();
        assert_eq!(mode(&opening), Label::YieldBehind, "{opening:?}");
        // Closing 0.25 s/s for 6 s: -1.5 s.
        let closing = label(&interaction(8.0, |t| 3.0 - 0.25 * (t - 1.0).clamp(0.0, 6.0))).unwrap();
        assert_eq!(mode(&closing), Label::GapClosing, "{closing:?}");
        // Opening fast enough but only 0.6 s in total: do nothing.
        let small = label(&interaction(8.0, |t| 1.5 + 0.3 * (t - 1.0).clamp(0.0, 2.0))).unwrap();
        assert!(small.iter().all(|l| *l == Label::DoNothing), "{small:?}");
        // Slow drift below the rate threshold, 1.6 s in total: do nothing.
        let drift = label(&interaction(30.0, |t| 1.5 + 0.055 * t)).unwrap();
        assert!(drift.iter().all(|l| *l == Label::DoNothing));
        // Too short.
        assert!(label(&interaction(2.5, |_| 2.0)).is_none());
    }
}
