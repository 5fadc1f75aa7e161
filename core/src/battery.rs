//! Batteries and charging (the paper's Section VII: energy is ignored there).
//!
//! **Model.** Robot i holds E_i joules, 0 ≤ E_i ≤ C (C = `capacity_wh` · 3600). While it flies
//! (covering, or flying home; also when it holds still in the air)
//!
//! dE/dt = −(P_hover + k_travel · ‖u‖),
//!
//! integrated once per step with the command u the robot applied (E ← E − (P_hover +
//! k_travel‖u‖)·dt). Landed at its base it charges at P_charge (E ← min(C, E + P_charge·dt)) until
//! full; a landed robot, charging or not, draws nothing.
//!
//! **Initial charge.** Robot i of n (0-based) starts with C · (1 − s·i/n), s =
//! `initial_spread_fraction`, so the robots do not all leave at once.
//!
//! **Return rule.** A working robot at distance d from its base heads home when
//!
//! E ≤ E_home(d) + E_reserve,  E_reserve = `reserve_fraction` · C,
//!
//! where E_home(d) = P_hover · (T(d) + 2·dt) + k_travel · d bounds the energy of the flight home
//! when nothing is in the way. The flight home is the proportional approach of the paper's
//! controller aimed at the base, its length capped at the speed limit:
//! u = (b − p)·min(γ_p, v_max/‖b − p‖) (γ_p = `control.approach_gain_per_s`, v_max =
//! `control.cbf.max_speed_mps`), filtered by the CBF-QP like every command. The robot lands once
//! it is within `landing_radius_m` (r) of its base. Undisturbed, it flies at v_max until d = v_max/γ_p,
//! then d decays by the factor (1 − γ_p·dt) per step, so it needs at most T(d)/dt + 2 steps with
//!
//! T(d) = max(0, d − max(v_max/γ_p, r))/v_max + max(0, ln(min(d, v_max/γ_p)/r))/γ_p
//!
//! (each phase rounds up by at most one step, and (1 − x) ≤ e^{−x}), and it travels at most d.
//!
//! **Why no robot runs empty.** The rule is checked every step; between two checks E falls by at
//! most one step's drain and E_home grows by at most what one step's motion adds, so a robot
//! leaves with at least E_home(d) + E_reserve − ε, ε ≤ (P_hover + k_travel·√2·v_max)·dt +
//! (P_hover/(γ_p·r) + k_travel)·√2·v_max·dt (about 12 J with the defaults, against a reserve of
//! 720 J). The CBF-QP can only slow a robot down or bend its path (it never adds speed along
//! the way home beyond v_max): the extra time t_cbf and extra path l_cbf it causes cost
//! P_hover·t_cbf + k_travel·l_cbf, and the reserve pays for them. So a robot lands with
//! E ≥ E_reserve − ε − P_hover·t_cbf − k_travel·l_cbf > 0 as long as the CBF delays a flight home
//! by less than (E_reserve − ε)/P_hover (35 s with the defaults). The headless runner measures
//! both the energy at every landing and each flight's delay against T(d) (`BatteryStats`).

use crate::cbf::filter;
use crate::coverage::{ControlOutput, ControllerParams};
use crate::geom::Vec2;
use serde::{Deserialize, Serialize};

pub use crate::config::battery::BatteryConfig;

/// What the return rule needs of the controller: γ_p, v_max and the step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HomeFlight {
    pub approach_gain_per_s: f64,
    pub max_speed_mps: f64,
    pub dt_s: f64,
}

/// One battery's model: the config and the flight home.
#[derive(Clone, Debug, PartialEq)]
pub struct BatteryModel {
    pub cfg: BatteryConfig,
    pub flight: HomeFlight,
}

impl BatteryModel {
    /// One step's drain while flying with command `u`: (P_hover + k_travel·‖u‖)·dt.
    pub fn drain_j(&self, u: Vec2) -> f64 {
        (self.cfg.hover_power_w + self.cfg.travel_energy_j_per_m * u.norm()) * self.flight.dt_s
    }

    /// One step of the battery physics alone (swarm_sim, which knows no modes): flying with
    /// command `u` drains [`BatteryModel::drain_j`]; `landed` charges at P_charge up to C. The
    /// result is never below 0 (an empty battery is reported, not modelled further).
    pub fn physics_step(&self, energy_j: f64, u: Vec2, landed: bool) -> f64 {
        if landed {
            (energy_j + self.cfg.charge_power_w * self.flight.dt_s).min(self.cfg.capacity_j())
        } else {
            (energy_j - self.drain_j(u)).max(0.0)
        }
    }

    /// T(d): the undisturbed flight time home from distance `d` (module docs).
    pub fn trip_time_s(&self, d: f64) -> f64 {
        let (g, v, r) = (self.flight.approach_gain_per_s, self.flight.max_speed_mps, self.cfg.landing_radius_m);
        let d_sat = v / g;
        let fast = (d - d_sat.max(r)).max(0.0) / v;
        let slow = (d.min(d_sat) / r).ln().max(0.0) / g;
        fast + slow
    }

    /// E_home(d) = P_hover · (T(d) + 2·dt) + k_travel · d.
    pub fn energy_home_j(&self, d: f64) -> f64 {
        self.cfg.hover_power_w * (self.trip_time_s(d) + 2.0 * self.flight.dt_s) + self.cfg.travel_energy_j_per_m * d
    }

    /// E_home(d) + E_reserve: a working robot at distance `d` heads home at or below this.
    pub fn return_threshold_j(&self, d: f64) -> f64 {
        self.energy_home_j(d) + self.cfg.reserve_j()
    }
}

/// The flight home: u = (b − p)·min(γ_p, v_max/‖b − p‖), filtered by the CBF-QP against the
/// `others` within 2R (as [`crate::coverage::control`] does); no sensing (zero integrals).
pub fn home_control(
    p: Vec2,
    base: Vec2,
    radius: f64,
    others: &[Vec2],
    params: &ControllerParams,
    scratch: &mut Vec<Vec2>,
) -> ControlOutput {
    let to = base - p;
    let d = to.norm();
    let v = params.cbf.max_speed_mps;
    let u_nom = if d > 0.0 { to * params.approach_gain.min(v / d) } else { Vec2::zeros() };
    let reach2 = 4.0 * radius * radius;
    scratch.clear();
    scratch.extend(others.iter().copied().filter(|q| (q - p).norm_squared() <= reach2));
    let cbf = filter(p, u_nom, scratch, &params.cbf);
    ControlOutput { u_cov: u_nom, inside: false, integrals: Default::default(), cbf }
}

/// Where a robot is in its battery cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Flying its task (or waiting in the air for one).
    Working,
    /// Flying home to charge.
    Returning,
    /// Landed at its base, charging.
    Charging,
    /// Landed and full, waiting to be taken back into the allocation.
    Ready,
}

/// What a battery's owner must do after [`RobotBattery::before_step`] or
/// [`RobotBattery::after_step`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transition {
    /// Working → Returning: send the robot home; it leaves the allocation.
    GoHome,
    /// Returning → Charging: land it at its base.
    Landed,
    /// Charging → Ready: full; it may rejoin.
    Charged,
}

/// The battery cycle's state machine, one for every owner of a battery (the headless runner's
/// [`RobotBattery`], which integrates the energy itself, and the coverage controller, which
/// hears it in `/robot_N/battery_state`): Working →(the return rule) Returning →(within the
/// landing radius) Charging →(full) Ready →(taken back) Working. The owner supplies the energy,
/// the distance home and whether the battery is full; the cycle decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cycle {
    mode: Mode,
}

impl Default for Cycle {
    fn default() -> Self {
        Cycle { mode: Mode::Working }
    }
}

impl Cycle {
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The return rule: a working robot with `energy_j` ≤ E_home(d) + E_reserve at `d` from its
    /// base heads home.
    pub fn check_return(&mut self, model: &BatteryModel, energy_j: f64, d: f64) -> Option<Transition> {
        (self.mode == Mode::Working && energy_j <= model.return_threshold_j(d)).then(|| {
            self.mode = Mode::Returning;
            Transition::GoHome
        })
    }

    /// A robot flying home lands once it is within the landing radius of its base.
    pub fn check_landing(&mut self, model: &BatteryModel, d: f64) -> Option<Transition> {
        (self.mode == Mode::Returning && d <= model.cfg.landing_radius_m).then(|| {
            self.mode = Mode::Charging;
            Transition::Landed
        })
    }

    /// A charging robot whose battery is `full` is ready to rejoin.
    pub fn check_charged(&mut self, full: bool) -> Option<Transition> {
        (self.mode == Mode::Charging && full).then(|| {
            self.mode = Mode::Ready;
            Transition::Charged
        })
    }

    /// Ready → Working (taken back into the allocation, or at once without re-allocation);
    /// whether it took off.
    pub fn take_off(&mut self) -> bool {
        let ready = self.mode == Mode::Ready;
        if ready {
            self.mode = Mode::Working;
        }
        ready
    }
}

/// One robot's battery and what it measured (the headless runner's: it integrates the energy).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotBattery {
    pub energy_j: f64,
    cycle: Cycle,
    pub stats: BatteryStats,
    /// The current flight home: its start time and T(d) at the start.
    trip: Option<(f64, f64)>,
}

/// A battery's record over a run.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct BatteryStats {
    /// Least energy over the run (J).
    pub min_energy_j: f64,
    /// Least energy at a landing (J; ∞ if it never flew home).
    pub min_landing_j: f64,
    /// Time landed and charging (s).
    pub charging_s: f64,
    /// Time away from work: flying home, charging and waiting to rejoin (s).
    pub away_s: f64,
    /// Flights home.
    pub returns: usize,
    /// Largest (flight time home − T(d)) over the flights home (s; the CBF's delay).
    pub worst_delay_s: f64,
}

impl RobotBattery {
    /// Robot `i` of `n` at the start, working.
    pub fn new(model: &BatteryModel, i: usize, n: usize) -> RobotBattery {
        let e = model.cfg.initial_energy_j(i, n);
        RobotBattery {
            energy_j: e,
            cycle: Cycle::default(),
            stats: BatteryStats {
                min_energy_j: e,
                min_landing_j: f64::INFINITY,
                worst_delay_s: f64::NEG_INFINITY,
                ..Default::default()
            },
            trip: None,
        }
    }

    pub fn mode(&self) -> Mode {
        self.cycle.mode()
    }

    /// At time `t`, before the step, `d` from its base: applies the return rule to a working
    /// robot, charges a landed one for one step.
    pub fn before_step(&mut self, model: &BatteryModel, t: f64, d: f64) -> Option<Transition> {
        let dt = model.flight.dt_s;
        if self.mode() != Mode::Working {
            self.stats.away_s += dt;
        }
        match self.mode() {
            Mode::Working => {
                let go = self.cycle.check_return(model, self.energy_j, d);
                if go.is_some() {
                    self.trip = Some((t, model.trip_time_s(d)));
                    self.stats.returns += 1;
                }
                go
            }
            Mode::Charging => {
                self.stats.charging_s += dt;
                self.energy_j = model.physics_step(self.energy_j, Vec2::zeros(), true);
                self.cycle.check_charged(self.energy_j >= model.cfg.capacity_j())
            }
            _ => None,
        }
    }

    /// After a step in which the robot flew with command `u`, now `d` from its base at time
    /// `t` (the step's end): drains, and lands a robot flying home within the landing radius.
    pub fn after_step(&mut self, model: &BatteryModel, t: f64, u: Vec2, d: f64) -> Option<Transition> {
        if !matches!(self.mode(), Mode::Working | Mode::Returning) {
            return None;
        }
        self.energy_j -= model.drain_j(u);
        self.stats.min_energy_j = self.stats.min_energy_j.min(self.energy_j);
        let landed = self.cycle.check_landing(model, d);
        if landed.is_some() {
            self.stats.min_landing_j = self.stats.min_landing_j.min(self.energy_j);
            if let Some((t0, expect)) = self.trip.take() {
                self.stats.worst_delay_s = self.stats.worst_delay_s.max(t - t0 - expect);
            }
        }
        landed
    }

    /// Ready → Working (taken back into the allocation, or at once without re-allocation).
    pub fn take_off(&mut self) {
        self.cycle.take_off();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::v2;

    fn model() -> BatteryModel {
        BatteryModel {
            cfg: BatteryConfig { enabled: true, ..Default::default() },
            flight: HomeFlight { approach_gain_per_s: 1.0, max_speed_mps: 1.0, dt_s: 0.02 },
        }
    }

    #[test]
    fn one_step_of_drain_is_hover_plus_travel_by_hand() {
        let m = model();
        // u = (0.6, 0.8): ‖u‖ = 1 m/s. (20 W + 5 J/m · 1 m/s) · 0.02 s = 0.5 J.
        assert!((m.drain_j(v2(0.6, 0.8)) - 0.5).abs() < 1e-12);
        // Holding still costs the hover power alone: 20 W · 0.02 s = 0.4 J.
        assert!((m.drain_j(Vec2::zeros()) - 0.4).abs() < 1e-12);
        let mut b = RobotBattery::new(&m, 0, 6);
        assert_eq!(b.energy_j, 7200.0);
        b.after_step(&m, 0.02, v2(0.6, 0.8), 5.0);
        assert!((b.energy_j - 7199.5).abs() < 1e-9, "{}", b.energy_j);
        // Robot 3 of 6 starts at 7200 · (1 − 0.9 · 3/6) = 3960 J.
        assert!((RobotBattery::new(&m, 3, 6).energy_j - 3960.0).abs() < 1e-9);
    }

    #[test]
    fn the_return_rule_triggers_exactly_at_the_hand_computed_threshold() {
        let m = model();
        // d = 10 m, γ = 1, v = 1, r = 0.05: T = (10 − 1)/1 + ln(1/0.05)/1 = 9 + ln 20 s.
        let t = 9.0 + 20f64.ln();
        assert!((m.trip_time_s(10.0) - t).abs() < 1e-12);
        // E_home = 20 · (T + 0.04) + 5 · 10; reserve = 0.1 · 7200 = 720 J.
        let thr = 20.0 * (t + 0.04) + 50.0 + 720.0;
        assert!((m.return_threshold_j(10.0) - thr).abs() < 1e-9);
        let mut b = RobotBattery::new(&m, 0, 1);
        b.energy_j = thr + 1e-6;
        assert_eq!(b.before_step(&m, 1.0, 10.0), None, "just above the threshold: keeps working");
        b.energy_j = thr;
        assert_eq!(b.before_step(&m, 1.0, 10.0), Some(Transition::GoHome));
        assert_eq!(b.mode(), Mode::Returning);
        // Inside the landing radius the flight takes no time; within v/γ only the slow phase.
        assert_eq!(m.trip_time_s(0.01), 0.0);
        assert!((m.trip_time_s(0.5) - 10f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn a_battery_lands_charges_to_full_and_is_ready() {
        let m = model();
        let mut b = RobotBattery::new(&m, 0, 1);
        b.energy_j = 700.0;
        assert_eq!(b.before_step(&m, 0.0, 0.5), Some(Transition::GoHome));
        assert_eq!(b.after_step(&m, 0.02, v2(0.5, 0.0), 0.2), None);
        assert_eq!(b.after_step(&m, 0.04, v2(0.5, 0.0), 0.04), Some(Transition::Landed));
        assert_eq!(b.mode(), Mode::Charging);
        assert!((b.stats.min_landing_j - (700.0 - 2.0 * 0.45)).abs() < 1e-9);
        // No drain on the ground; 40 W · 0.02 s = 0.8 J a step up to 7200 J.
        assert_eq!(b.after_step(&m, 0.06, Vec2::zeros(), 0.0), None);
        let steps = ((7200.0 - b.energy_j) / 0.8_f64).ceil() as usize;
        for k in 0..steps - 1 {
            assert_eq!(b.before_step(&m, 0.1, 0.0), None, "step {k}");
        }
        assert_eq!(b.before_step(&m, 0.1, 0.0), Some(Transition::Charged));
        assert_eq!(b.energy_j, 7200.0);
        assert_eq!(b.mode(), Mode::Ready);
        b.take_off();
        assert_eq!(b.mode(), Mode::Working);
        assert_eq!(b.stats.returns, 1);
        assert!((b.stats.charging_s - steps as f64 * 0.02).abs() < 1e-9);
    }

    #[test]
    fn the_cycle_moves_only_along_its_arrows() {
        let m = model();
        let mut c = Cycle::default();
        assert_eq!(c.mode(), Mode::Working);
        // Out of turn nothing happens: a working robot neither lands, charges nor takes off.
        assert_eq!(c.check_landing(&m, 0.0), None);
        assert_eq!(c.check_charged(true), None);
        assert!(!c.take_off());
        let thr = m.return_threshold_j(2.0);
        assert_eq!(c.check_return(&m, thr + 1e-9, 2.0), None);
        assert_eq!(c.check_return(&m, thr, 2.0), Some(Transition::GoHome));
        assert_eq!(c.mode(), Mode::Returning);
        assert_eq!(c.check_return(&m, 0.0, 2.0), None, "already on its way");
        assert_eq!(c.check_charged(true), None);
        assert_eq!(c.check_landing(&m, 0.05 + 1e-9), None, "just outside r = 0.05 m");
        assert_eq!(c.check_landing(&m, 0.05), Some(Transition::Landed));
        assert_eq!(c.mode(), Mode::Charging);
        assert_eq!(c.check_charged(false), None);
        assert!(!c.take_off(), "charging robots stay down");
        assert_eq!(c.check_charged(true), Some(Transition::Charged));
        assert_eq!(c.mode(), Mode::Ready);
        assert!(c.take_off());
        assert_eq!(c.mode(), Mode::Working);
    }

    #[test]
    fn the_flight_home_is_capped_at_the_speed_limit_and_proportional_near_the_base() {
        let params = ControllerParams::default();
        let mut s = Vec::new();
        let far = home_control(v2(0.0, 0.0), v2(3.0, 4.0), 2.0, &[], &params, &mut s);
        assert!((far.cbf.u - v2(0.6, 0.8)).norm() < 1e-12, "{:?}", far.cbf.u);
        let near = home_control(v2(0.0, 0.0), v2(0.3, 0.4), 2.0, &[], &params, &mut s);
        assert!((near.cbf.u - v2(0.3, 0.4)).norm() < 1e-12);
        // A robot sitting on the line home slows it (the CBF only removes speed).
        let blocked = home_control(v2(0.0, 0.0), v2(3.0, 0.0), 2.0, &[v2(0.2, 0.0)], &params, &mut s);
        assert!(blocked.cbf.u.x < 0.99, "{:?}", blocked.cbf.u);
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = "adaptive.battery";
        for (name, c) in [
            ("capacity_wh", BatteryConfig { capacity_wh: 0.0, ..Default::default() }),
            ("hover_power_w", BatteryConfig { hover_power_w: f64::NAN, ..Default::default() }),
            ("travel_energy_j_per_m", BatteryConfig { travel_energy_j_per_m: -1.0, ..Default::default() }),
            ("reserve_fraction", BatteryConfig { reserve_fraction: 1.0, ..Default::default() }),
            ("charge_power_w", BatteryConfig { charge_power_w: 0.0, ..Default::default() }),
            ("initial_spread_fraction", BatteryConfig { initial_spread_fraction: 1.0, ..Default::default() }),
            ("landing_radius_m", BatteryConfig { landing_radius_m: 2.0, ..Default::default() }),
            ("voltage_v", BatteryConfig { voltage_v: 0.0, ..Default::default() }),
        ] {
            assert_eq!(c.validate(p).unwrap_err().field, format!("{p}.{name}"));
        }
        assert!(BatteryConfig::default().validate(p).is_ok());
    }
}
