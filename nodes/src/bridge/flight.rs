//! The vehicles' side of a mission without I/O: per robot a flight phase, the setpoint it
//! streams and the safety monitors; time is passed in.
//!
//! Every phase streams full-state setpoints (position, velocity feed-forward, yaw):
//! - **Climbing**: a minimum-jerk ramp from where the robot stands to its mission altitude in
//!   `takeoff_duration_s`; it is **Flying** once within `altitude_tolerance_m` of it, or reported
//!   and landed (left out) `altitude_timeout_s` after the ramp ended.
//! - **Flying**: while the mission covers, the reference position integrates the robot's latest
//!   command (`cmd_vel`, world frame) at the setpoint rate, never more than `leash_m` ahead of
//!   the measured position; the velocity feed-forward is the command. Otherwise it holds.
//! - **Hovering** (a safety reason): holds the reference; lands after `hover_before_land_s`.
//!   A robot whose commands went stale hovers and flies on if they come back in time.
//! - **Homing** (the operator's land or go-home): the reference flies to the robot's base at its
//!   altitude at `home_speed_mps` per axis; within [`HOME_RADIUS_M`] of it, the robot descends.
//! - **Stopped** (emergency stop): no more setpoints (the backend stops the motors).
//! - **Descending**: a minimum-jerk ramp down to the ground height it took off from, then
//!   **Landed** (no more setpoints; the backend tells the firmware the stream ended).
//!
//! Monitors, every tick, for a robot in the air: its pose older than `pose_timeout_s` → hover,
//! then land; outside the geofence (the field grown by `geofence_margin_m`, below
//! `max_altitude_m`) → hover (at the fence), then land; its battery voltage (hardware) below its
//! critical voltage for [`LOW_VOLTAGE_FOR`] → land.

use crate::time::Moment;
use coverage_core::config::flight::FlightConfig;
use coverage_core::geom::Field;
use coverage_core::geom::{v2, Vec2};
use std::time::Duration;

/// How long a battery voltage must stay below the critical one before the robot lands (a motor
/// burst sags the voltage for a moment).
pub const LOW_VOLTAGE_FOR: Duration = Duration::from_secs(1);

/// A homing robot descends once its reference is this close to its base (horizontally).
pub const HOME_RADIUS_M: f64 = 0.05;

/// A point or velocity in the world frame, m or m/s.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct P3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl P3 {
    pub fn new(x: f64, y: f64, z: f64) -> P3 {
        P3 { x, y, z }
    }
    pub fn xy(self) -> Vec2 {
        v2(self.x, self.y)
    }
    pub fn dist(self, o: P3) -> f64 {
        ((self.x - o.x).powi(2) + (self.y - o.y).powi(2) + (self.z - o.z).powi(2)).sqrt()
    }
}

/// One full-state setpoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint {
    pub pos: P3,
    pub vel: P3,
    pub yaw_rad: f64,
}

/// Why a robot hovers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HoverReason {
    StalePose,
    Geofence,
    NoCommand,
    Operator,
}

impl HoverReason {
    pub fn as_str(self) -> &'static str {
        match self {
            HoverReason::StalePose => "pose stale",
            HoverReason::Geofence => "outside the geofence",
            HoverReason::NoCommand => "no fresh cmd_vel",
            HoverReason::Operator => "operator",
        }
    }
}

/// Where one robot's flight is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FlightPhase {
    Grounded,
    Climbing {
        from: P3,
        t0: Moment,
    },
    Flying,
    Hovering {
        since: Moment,
        why: HoverReason,
    },
    /// Flying back to its base at its altitude (the operator's land or go-home), then down.
    Homing,
    Descending {
        from: P3,
        t0: Moment,
    },
    Landed,
    /// Emergency stop: no more setpoints, for good.
    Stopped,
}

/// A robot's latest command as the mission sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// Fresh: fly it.
    Fresh(Vec2),
    /// Older than the dead-man limit: hover.
    Stale,
    /// None received yet (start-up): hold.
    NotYet,
}

/// Something the operator must hear about (the shell logs it).
#[derive(Clone, Debug, PartialEq)]
pub enum FlightEvent {
    AtAltitude { robot: usize, z: f64 },
    LeftOut { robot: usize, z: f64, want: f64 },
    Hover { robot: usize, why: HoverReason },
    Resumed { robot: usize },
    Landing { robot: usize, why: &'static str },
    Landed { robot: usize, z: f64 },
    Homing { robot: usize },
}

/// Per-robot measurements of a flight.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotReport {
    pub name: String,
    pub altitude_m: f64,
    /// Reached its altitude (else left out).
    pub took_off: bool,
    pub left_out: bool,
    /// Horizontal distance reference → measured while covering: max and mean, m.
    pub tracking_max_m: f64,
    pub tracking_sum_m: f64,
    pub tracking_samples: u64,
    /// Measured altitude while covering: min and max, m.
    pub cover_z_min_m: f64,
    pub cover_z_max_m: f64,
    /// Largest time between two setpoints while in the air, s.
    pub max_setpoint_gap_s: f64,
    pub setpoints: u64,
    /// Safety hovers by reason.
    pub hovers: Vec<String>,
    /// The last measured height, m.
    pub final_z_m: f64,
    /// The lowest battery voltage reported (hardware), V; NaN without reports.
    pub battery_min_v: f64,
}

struct Robot {
    phase: FlightPhase,
    altitude: f64,
    ground_z: f64,
    /// Its base (the take-off pad, horizontally).
    home: Vec2,
    reference: P3,
    pose: Option<(P3, Moment)>,
    last_setpoint: Option<Moment>,
    /// Since when the battery voltage is below `critical` (V).
    low_voltage: Option<Moment>,
    report: RobotReport,
}

/// Every robot's flight.
pub struct Flight {
    pub cfg: FlightConfig,
    fence_min: Vec2,
    fence_max: Vec2,
    robots: Vec<Robot>,
    last_tick: Option<Moment>,
    /// Smallest 3-D distance between two robots in the air, m.
    pub min_distance_3d_m: f64,
    /// Homing speed per axis, m/s (the actuator box of the plan).
    pub home_speed_mps: f64,
}

/// s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and ds/dτ on [0, 1].
pub fn min_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    (t * t * t * (10.0 - 15.0 * t + 6.0 * t * t), 30.0 * t * t * (1.0 - t) * (1.0 - t))
}

impl Flight {
    /// `names[i]` is robot i + 1's Crazyflie; `field` is the mission's field.
    pub fn new(cfg: FlightConfig, field: &Field, names: &[String]) -> Flight {
        let m = cfg.geofence_margin_m;
        let robots = names
            .iter()
            .enumerate()
            .map(|(i, name)| Robot {
                phase: FlightPhase::Grounded,
                altitude: cfg.altitude_of(i),
                ground_z: 0.0,
                home: v2(0.0, 0.0),
                reference: P3::default(),
                pose: None,
                last_setpoint: None,
                low_voltage: None,
                report: RobotReport {
                    name: name.clone(),
                    altitude_m: cfg.altitude_of(i),
                    cover_z_min_m: f64::INFINITY,
                    cover_z_max_m: f64::NEG_INFINITY,
                    battery_min_v: f64::NAN,
                    ..RobotReport::default()
                },
            })
            .collect();
        Flight {
            fence_min: v2(field.min.x - m, field.min.y - m),
            fence_max: v2(field.max.x + m, field.max.y + m),
            cfg,
            robots,
            last_tick: None,
            min_distance_3d_m: f64::INFINITY,
            home_speed_mps: 0.3,
        }
    }

    pub fn n(&self) -> usize {
        self.robots.len()
    }

    pub fn phase(&self, i: usize) -> FlightPhase {
        self.robots[i].phase
    }

    /// Robot `i`'s (0-based) latest measured position.
    pub fn pose(&self, i: usize) -> Option<P3> {
        self.robots[i].pose.map(|(p, _)| p)
    }

    pub fn has_every_pose(&self) -> bool {
        self.robots.iter().all(|r| r.pose.is_some())
    }

    /// Robots (1-based) without a pose yet.
    pub fn without_pose(&self) -> Vec<usize> {
        (0..self.n()).filter(|&i| self.robots[i].pose.is_none()).map(|i| i + 1).collect()
    }

    /// A measured position of robot `i` (0-based).
    pub fn on_pose(&mut self, i: usize, p: P3, now: Moment) {
        if let Some(r) = self.robots.get_mut(i) {
            r.pose = Some((p, now));
            r.report.final_z_m = p.z;
        }
    }

    /// A battery voltage of robot `i` (0-based) against its critical voltage.
    pub fn on_voltage(&mut self, i: usize, v: f64, critical_v: f64, now: Moment) {
        let Some(r) = self.robots.get_mut(i) else { return };
        if !v.is_finite() {
            return;
        }
        r.report.battery_min_v = if r.report.battery_min_v.is_nan() { v } else { r.report.battery_min_v.min(v) };
        if v < critical_v {
            r.low_voltage.get_or_insert(now);
        } else {
            r.low_voltage = None;
        }
    }

    /// Every grounded robot starts its climb from where it stands.
    pub fn take_off(&mut self, now: Moment) {
        for r in &mut self.robots {
            if let (FlightPhase::Grounded, Some((p, _))) = (r.phase, r.pose) {
                r.ground_z = p.z;
                r.home = p.xy();
                r.reference = p;
                r.phase = FlightPhase::Climbing { from: p, t0: now };
            }
        }
    }

    /// Every robot in the air descends (the mission ends); one flying home lands at its pad.
    pub fn land_all(&mut self, now: Moment) -> Vec<FlightEvent> {
        let landing: Vec<usize> = (0..self.n()).filter(|&i| self.robots[i].phase != FlightPhase::Homing).collect();
        landing.into_iter().filter_map(|i| self.land(i, now, "mission end")).collect()
    }

    fn land(&mut self, i: usize, now: Moment, why: &'static str) -> Option<FlightEvent> {
        let r = &mut self.robots[i];
        match r.phase {
            FlightPhase::Climbing { .. } | FlightPhase::Flying | FlightPhase::Hovering { .. } | FlightPhase::Homing => {
                r.phase = FlightPhase::Descending { from: r.reference, t0: now };
                Some(FlightEvent::Landing { robot: i + 1, why })
            }
            _ => None,
        }
    }

    /// Robot `i` (0-based) flies home and lands there (None if it is not in the air to do so).
    pub fn go_home(&mut self, i: usize) -> Option<FlightEvent> {
        let r = &mut self.robots[i];
        match r.phase {
            FlightPhase::Climbing { .. } | FlightPhase::Flying | FlightPhase::Hovering { .. } => {
                r.phase = FlightPhase::Homing;
                Some(FlightEvent::Homing { robot: i + 1 })
            }
            _ => None,
        }
    }

    /// Emergency stop: every robot streams nothing from now on.
    pub fn stop_all(&mut self) {
        for r in &mut self.robots {
            r.phase = FlightPhase::Stopped;
        }
    }

    /// An operator's pause ends: a robot that hovers for it flies on.
    pub fn resume(&mut self, i: usize) -> Option<FlightEvent> {
        let r = &mut self.robots[i];
        if let FlightPhase::Hovering { why: HoverReason::Operator, .. } = r.phase {
            r.phase = FlightPhase::Flying;
            return Some(FlightEvent::Resumed { robot: i + 1 });
        }
        None
    }

    /// Robot `i` hovers for `why` (an operator's pause, or a monitor).
    pub fn hover(&mut self, i: usize, why: HoverReason, now: Moment) -> Option<FlightEvent> {
        let r = &mut self.robots[i];
        match r.phase {
            FlightPhase::Flying | FlightPhase::Climbing { .. } => {
                r.phase = FlightPhase::Hovering { since: now, why };
                r.report.hovers.push(why.as_str().to_owned());
                Some(FlightEvent::Hover { robot: i + 1, why })
            }
            _ => None,
        }
    }

    /// Whether every robot has finished its climb (flying, or left out).
    pub fn climbs_done(&self) -> bool {
        self.robots.iter().all(|r| !matches!(r.phase, FlightPhase::Climbing { .. } | FlightPhase::Grounded))
    }

    /// Whether every robot is down (or stopped).
    pub fn all_landed(&self) -> bool {
        self.robots
            .iter()
            .all(|r| matches!(r.phase, FlightPhase::Landed | FlightPhase::Grounded | FlightPhase::Stopped))
    }

    /// Whether robot `i` takes part in coverage (flying or hovering for a fault that may clear).
    pub fn in_mission(&self, i: usize) -> bool {
        matches!(
            self.robots[i].phase,
            FlightPhase::Flying | FlightPhase::Hovering { why: HoverReason::NoCommand | HoverReason::Operator, .. }
        )
    }

    fn in_air(phase: FlightPhase) -> bool {
        matches!(
            phase,
            FlightPhase::Climbing { .. }
                | FlightPhase::Flying
                | FlightPhase::Hovering { .. }
                | FlightPhase::Homing
                | FlightPhase::Descending { .. }
        )
    }

    fn inside_fence(&self, p: P3) -> bool {
        p.x >= self.fence_min.x
            && p.x <= self.fence_max.x
            && p.y >= self.fence_min.y
            && p.y <= self.fence_max.y
            && p.z <= self.cfg.max_altitude_m
    }

    /// One setpoint tick at `now`: monitors, phase changes, and each robot's setpoint (None:
    /// nothing to stream). `command(i)` is robot i's latest command; `covering` whether the
    /// mission covers (else flying robots hold).
    pub fn tick(
        &mut self,
        now: Moment,
        covering: bool,
        command: impl Fn(usize) -> Command,
    ) -> (Vec<Option<Setpoint>>, Vec<FlightEvent>) {
        let dt = self.last_tick.map_or(0.0, |t| now.saturating_duration_since(t).as_secs_f64());
        self.last_tick = Some(now);
        let mut events = Vec::new();
        let pose_timeout = Duration::from_secs_f64(self.cfg.pose_timeout_s);
        let hover_for = Duration::from_secs_f64(self.cfg.hover_before_land_s);
        for i in 0..self.n() {
            let (phase, pose) = (self.robots[i].phase, self.robots[i].pose);
            // Monitors: a stale pose, the geofence.
            if matches!(phase, FlightPhase::Climbing { .. } | FlightPhase::Flying | FlightPhase::Homing)
                || matches!(phase, FlightPhase::Hovering { why: HoverReason::NoCommand | HoverReason::Operator, .. })
            {
                let stale = pose.is_none_or(|(_, at)| now.saturating_duration_since(at) > pose_timeout);
                let outside = pose.is_some_and(|(p, _)| !self.inside_fence(p));
                let why = if stale {
                    Some(HoverReason::StalePose)
                } else if outside {
                    Some(HoverReason::Geofence)
                } else {
                    None
                };
                if let Some(why) = why {
                    let r = &mut self.robots[i];
                    if why == HoverReason::Geofence {
                        r.reference.x = r.reference.x.clamp(self.fence_min.x, self.fence_max.x);
                        r.reference.y = r.reference.y.clamp(self.fence_min.y, self.fence_max.y);
                        r.reference.z = r.reference.z.min(self.cfg.max_altitude_m);
                    }
                    r.phase = FlightPhase::Hovering { since: now, why };
                    r.report.hovers.push(why.as_str().to_owned());
                    events.push(FlightEvent::Hover { robot: i + 1, why });
                }
            }
            let low = self.robots[i].low_voltage.is_some_and(|t| now.saturating_duration_since(t) >= LOW_VOLTAGE_FOR);
            if low
                && matches!(
                    self.robots[i].phase,
                    FlightPhase::Climbing { .. }
                        | FlightPhase::Flying
                        | FlightPhase::Hovering { .. }
                        | FlightPhase::Homing
                )
            {
                events.extend(self.land(i, now, "battery critical"));
            }
            let phase = self.robots[i].phase;
            match phase {
                FlightPhase::Climbing { t0, .. } => {
                    let r = &mut self.robots[i];
                    let since = now.saturating_duration_since(t0).as_secs_f64();
                    let z = pose.map_or(f64::NAN, |(p, _)| p.z);
                    if since >= self.cfg.takeoff_duration_s && (z - r.altitude).abs() <= self.cfg.altitude_tolerance_m {
                        r.phase = FlightPhase::Flying;
                        r.report.took_off = true;
                        events.push(FlightEvent::AtAltitude { robot: i + 1, z });
                    } else if since >= self.cfg.takeoff_duration_s + self.cfg.altitude_timeout_s {
                        r.report.left_out = true;
                        events.push(FlightEvent::LeftOut { robot: i + 1, z, want: r.altitude });
                        events.extend(self.land(i, now, "did not reach its altitude"));
                    }
                }
                FlightPhase::Flying => match command(i) {
                    Command::Stale if covering => {
                        events.extend(self.hover(i, HoverReason::NoCommand, now));
                    }
                    _ => {}
                },
                FlightPhase::Hovering { since, why } => {
                    if why == HoverReason::NoCommand && matches!(command(i), Command::Fresh(_)) {
                        self.robots[i].phase = FlightPhase::Flying;
                        events.push(FlightEvent::Resumed { robot: i + 1 });
                    } else if why != HoverReason::Operator && now.saturating_duration_since(since) >= hover_for {
                        events.extend(self.land(i, now, why.as_str()));
                    }
                }
                FlightPhase::Descending { t0, .. } => {
                    if now.saturating_duration_since(t0).as_secs_f64() >= self.cfg.land_duration_s {
                        let r = &mut self.robots[i];
                        r.phase = FlightPhase::Landed;
                        events.push(FlightEvent::Landed { robot: i + 1, z: pose.map_or(f64::NAN, |(p, _)| p.z) });
                    }
                }
                FlightPhase::Homing => {
                    let r = &self.robots[i];
                    if (r.reference.xy() - r.home).norm() <= HOME_RADIUS_M {
                        events.extend(self.land(i, now, "home"));
                    }
                }
                FlightPhase::Grounded | FlightPhase::Landed | FlightPhase::Stopped => {}
            }
        }
        let sps = (0..self.n()).map(|i| self.setpoint(i, now, dt, covering, command(i))).collect();
        self.check_distances();
        (sps, events)
    }

    /// Robot `i`'s setpoint now (and its bookkeeping).
    fn setpoint(&mut self, i: usize, now: Moment, dt: f64, covering: bool, cmd: Command) -> Option<Setpoint> {
        let yaw_rad = self.cfg.yaw_rad;
        let leash = self.cfg.leash_m;
        let (takeoff_s, land_s) = (self.cfg.takeoff_duration_s, self.cfg.land_duration_s);
        let home_speed = self.home_speed_mps;
        let r = &mut self.robots[i];
        let mut vel = P3::default();
        match r.phase {
            FlightPhase::Grounded | FlightPhase::Landed | FlightPhase::Stopped => return None,
            FlightPhase::Homing => {
                let to = r.home - r.reference.xy();
                let step = home_speed * dt;
                let (dx, dy) = (to.x.clamp(-step, step), to.y.clamp(-step, step));
                r.reference.x += dx;
                r.reference.y += dy;
                r.reference.z = r.altitude;
                if dt > 0.0 {
                    vel = P3::new(dx / dt, dy / dt, 0.0);
                }
            }
            FlightPhase::Climbing { from, t0 } => {
                let (s, ds) = min_jerk(now.saturating_duration_since(t0).as_secs_f64() / takeoff_s);
                r.reference = P3::new(from.x, from.y, from.z + (r.altitude - from.z) * s);
                vel.z = (r.altitude - from.z) * ds / takeoff_s;
            }
            FlightPhase::Flying => {
                r.reference.z = r.altitude;
                if let (true, Command::Fresh(u)) = (covering, cmd) {
                    r.reference.x += u.x * dt;
                    r.reference.y += u.y * dt;
                    vel = P3::new(u.x, u.y, 0.0);
                    if let Some((p, _)) = r.pose {
                        let off = r.reference.xy() - p.xy();
                        let d = off.norm();
                        if d > leash {
                            let o = off * (leash / d);
                            r.reference.x = p.x + o.x;
                            r.reference.y = p.y + o.y;
                        }
                        r.report.tracking_max_m = r.report.tracking_max_m.max(d.min(leash));
                        r.report.tracking_sum_m += d.min(leash);
                        r.report.tracking_samples += 1;
                        r.report.cover_z_min_m = r.report.cover_z_min_m.min(p.z);
                        r.report.cover_z_max_m = r.report.cover_z_max_m.max(p.z);
                    }
                }
            }
            FlightPhase::Hovering { .. } => {}
            FlightPhase::Descending { from, t0 } => {
                let (s, ds) = min_jerk(now.saturating_duration_since(t0).as_secs_f64() / land_s);
                r.reference = P3::new(from.x, from.y, from.z + (r.ground_z - from.z) * s);
                vel.z = (r.ground_z - from.z) * ds / land_s;
            }
        }
        if let Some(prev) = r.last_setpoint {
            r.report.max_setpoint_gap_s =
                r.report.max_setpoint_gap_s.max(now.saturating_duration_since(prev).as_secs_f64());
        }
        r.last_setpoint = Some(now);
        r.report.setpoints += 1;
        Some(Setpoint { pos: r.reference, vel, yaw_rad })
    }

    /// The smallest 3-D distance between robots in the air now (None with fewer than two).
    fn check_distances(&mut self) -> Option<f64> {
        let air: Vec<P3> =
            self.robots.iter().filter(|r| Self::in_air(r.phase)).filter_map(|r| r.pose.map(|p| p.0)).collect();
        let mut d = f64::INFINITY;
        for a in 0..air.len() {
            for b in a + 1..air.len() {
                d = d.min(air[a].dist(air[b]));
            }
        }
        self.min_distance_3d_m = self.min_distance_3d_m.min(d);
        d.is_finite().then_some(d)
    }

    /// Pairs (1-based) of robots in the air closer than `d_m` in 3-D.
    pub fn pairs_closer_than(&self, d_m: f64) -> Vec<(usize, usize, f64)> {
        let mut out = Vec::new();
        for a in 0..self.n() {
            for b in a + 1..self.n() {
                let (ra, rb) = (&self.robots[a], &self.robots[b]);
                if let (true, true, Some((pa, _)), Some((pb, _))) =
                    (Self::in_air(ra.phase), Self::in_air(rb.phase), ra.pose, rb.pose)
                {
                    let d = pa.dist(pb);
                    if d < d_m {
                        out.push((a + 1, b + 1, d));
                    }
                }
            }
        }
        out
    }

    /// Each robot's report.
    pub fn reports(&self) -> Vec<RobotReport> {
        self.robots.iter().map(|r| r.report.clone()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> FlightConfig {
        FlightConfig { pose_timeout_s: 0.3, hover_before_land_s: 1.0, ..FlightConfig::default() }
    }

    fn field() -> Field {
        Field { min: v2(0.0, 0.0), max: v2(2.0, 2.0), grid_size: 0.5 }
    }

    fn at(s: f64) -> Moment {
        Moment::ZERO + Duration::from_secs_f64(s)
    }

    /// Two robots at (0.5, 0.5) and (1.5, 0.5) on the ground, in the air at their altitudes at 3 s.
    fn airborne() -> Flight {
        let mut f = Flight::new(cfg(), &field(), &["cf1".into(), "cf2".into()]);
        f.on_pose(0, P3::new(0.5, 0.5, 0.0), at(0.0));
        f.on_pose(1, P3::new(1.5, 0.5, 0.0), at(0.0));
        f.take_off(at(0.0));
        f.on_pose(0, P3::new(0.5, 0.5, 0.5), at(3.0));
        f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(3.0));
        let (_, ev) = f.tick(at(3.0), false, |_| Command::NotYet);
        assert_eq!(ev.len(), 2, "{ev:?}");
        assert!(f.climbs_done());
        f
    }

    #[test]
    fn the_climb_is_a_minimum_jerk_ramp_to_each_robots_altitude() {
        let mut f = Flight::new(cfg(), &field(), &["cf1".into(), "cf2".into()]);
        f.on_pose(0, P3::new(0.5, 0.5, 0.0), at(0.0));
        f.on_pose(1, P3::new(1.5, 0.5, 0.02), at(0.0));
        f.take_off(at(0.0));
        // Half-way through the 2.5 s ramp: s(0.5) = 0.5, ds = 30/16.
        f.on_pose(0, P3::new(0.5, 0.5, 0.2), at(1.25));
        f.on_pose(1, P3::new(1.5, 0.5, 0.3), at(1.25));
        let (sp, ev) = f.tick(at(1.25), false, |_| Command::NotYet);
        assert!(ev.is_empty(), "{ev:?}");
        let a = sp[0].unwrap();
        assert!((a.pos.z - 0.25).abs() < 1e-12 && (a.vel.z - 0.5 * 1.875 / 2.5).abs() < 1e-12, "{a:?}");
        let b = sp[1].unwrap();
        assert!((b.pos.z - (0.02 + 0.73 * 0.5)).abs() < 1e-12 && b.pos.x == 1.5, "{b:?}");
        // A pose older than pose_timeout_s (0.3 s) during the climb: hover.
        let (_, ev) = f.tick(at(1.6), false, |_| Command::NotYet);
        assert_eq!(ev.len(), 2, "{ev:?}");
        assert!(matches!(f.phase(0), FlightPhase::Hovering { why: HoverReason::StalePose, .. }));
    }

    #[test]
    fn a_robot_short_of_its_altitude_is_left_out_and_lands() {
        let mut f = Flight::new(cfg(), &field(), &["cf1".into()]);
        f.on_pose(0, P3::new(0.5, 0.5, 0.0), at(0.0));
        f.take_off(at(0.0));
        f.on_pose(0, P3::new(0.5, 0.5, 0.2), at(5.4));
        let (_, ev) = f.tick(at(5.4), false, |_| Command::NotYet);
        assert!(ev.is_empty(), "{ev:?}");
        let (_, ev) = f.tick(at(5.5), false, |_| Command::NotYet);
        assert!(matches!(ev[0], FlightEvent::LeftOut { robot: 1, .. }), "{ev:?}");
        assert!(matches!(f.phase(0), FlightPhase::Descending { .. }));
        assert!(f.reports()[0].left_out);
    }

    #[test]
    fn a_command_moves_the_reference_with_velocity_feed_forward_on_a_leash() {
        let mut f = airborne();
        f.tick(at(3.0), true, |_| Command::Fresh(v2(0.2, 0.0)));
        f.on_pose(0, P3::new(0.5, 0.5, 0.5), at(3.1));
        f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(3.1));
        let (sp, _) = f.tick(at(3.1), true, |_| Command::Fresh(v2(0.2, 0.0)));
        let a = sp[0].unwrap();
        assert!((a.pos.x - 0.52).abs() < 1e-12 && a.pos.z == 0.5 && a.vel == P3::new(0.2, 0.0, 0.0), "{a:?}");
        // The robot does not follow: the reference stops leash_m (0.2 m) ahead of it.
        for k in 2..40 {
            f.on_pose(0, P3::new(0.5, 0.5, 0.5), at(3.0 + 0.1 * k as f64));
            f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(3.0 + 0.1 * k as f64));
            f.tick(at(3.0 + 0.1 * k as f64), true, |_| Command::Fresh(v2(0.2, 0.0)));
        }
        let (sp, _) = f.tick(at(6.95), true, |_| Command::Fresh(v2(0.0, 0.0)));
        assert!((sp[0].unwrap().pos.x - 0.7).abs() < 1e-9, "{:?}", sp[0]);
        assert!((f.reports()[0].tracking_max_m - 0.2).abs() < 1e-9);
    }

    #[test]
    fn a_stale_pose_hovers_then_lands() {
        let mut f = airborne();
        f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(3.5));
        let (_, ev) = f.tick(at(3.5), true, |_| Command::Fresh(v2(0.1, 0.0)));
        assert_eq!(ev, vec![FlightEvent::Hover { robot: 1, why: HoverReason::StalePose }]);
        let (sp, _) = f.tick(at(4.0), true, |_| Command::Fresh(v2(0.1, 0.0)));
        assert_eq!(sp[0].unwrap().vel, P3::default(), "a hover holds");
        let (_, ev) = f.tick(at(4.5), true, |_| Command::Fresh(v2(0.1, 0.0)));
        assert!(ev.contains(&FlightEvent::Landing { robot: 1, why: "pose stale" }), "{ev:?}");
        let (sp, ev) = f.tick(at(4.5 + 2.5), true, |_| Command::Fresh(v2(0.1, 0.0)));
        assert!(matches!(ev[..], [FlightEvent::Landed { robot: 1, .. }, ..]), "{ev:?}");
        assert!(sp[0].is_none(), "a landed robot streams nothing");
    }

    #[test]
    fn outside_the_geofence_hovers_at_the_fence_then_lands() {
        let mut f = airborne();
        f.on_pose(0, P3::new(-0.4, 0.5, 0.5), at(3.1));
        f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(3.1));
        let (sp, ev) = f.tick(at(3.1), true, |_| Command::Fresh(v2(-1.0, 0.0)));
        assert_eq!(ev, vec![FlightEvent::Hover { robot: 1, why: HoverReason::Geofence }]);
        assert!(sp[0].unwrap().pos.x >= -0.3 - 1e-12);
        f.on_pose(0, P3::new(-0.4, 0.5, 0.5), at(4.1));
        f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(4.1));
        let (_, ev) = f.tick(at(4.1), true, |_| Command::Fresh(v2(-1.0, 0.0)));
        assert!(ev.contains(&FlightEvent::Landing { robot: 1, why: "outside the geofence" }), "{ev:?}");
    }

    #[test]
    fn stale_commands_hover_resume_when_fresh_and_land_when_not() {
        let mut f = airborne();
        let fresh = |s: f64, f: &mut Flight| {
            f.on_pose(0, P3::new(0.5, 0.5, 0.5), at(s));
            f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(s));
        };
        fresh(3.2, &mut f);
        let (_, ev) = f.tick(at(3.2), true, |i| if i == 0 { Command::Stale } else { Command::Fresh(v2(0.0, 0.0)) });
        assert_eq!(ev, vec![FlightEvent::Hover { robot: 1, why: HoverReason::NoCommand }]);
        assert!(f.in_mission(0));
        fresh(3.4, &mut f);
        let (_, ev) = f.tick(at(3.4), true, |_| Command::Fresh(v2(0.0, 0.0)));
        assert_eq!(ev, vec![FlightEvent::Resumed { robot: 1 }]);
        fresh(3.6, &mut f);
        f.tick(at(3.6), true, |i| if i == 0 { Command::Stale } else { Command::Fresh(v2(0.0, 0.0)) });
        fresh(4.6, &mut f);
        let (_, ev) = f.tick(at(4.6), true, |i| if i == 0 { Command::Stale } else { Command::Fresh(v2(0.0, 0.0)) });
        assert!(ev.contains(&FlightEvent::Landing { robot: 1, why: "no fresh cmd_vel" }), "{ev:?}");
        // Without coverage (start-up, landing), no command is no fault.
        let mut g = airborne();
        let (_, ev) = g.tick(at(3.2), false, |_| Command::Stale);
        assert!(ev.is_empty());
    }

    #[test]
    fn a_battery_below_its_critical_voltage_for_a_second_lands_the_robot() {
        let mut f = airborne();
        let fresh = |s: f64, f: &mut Flight| {
            f.on_pose(0, P3::new(0.5, 0.5, 0.5), at(s));
            f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(s));
        };
        f.on_voltage(0, 3.6, 3.7, at(3.0));
        fresh(3.5, &mut f);
        let (_, ev) = f.tick(at(3.5), true, |_| Command::Fresh(v2(0.0, 0.0)));
        assert!(ev.is_empty(), "a sag shorter than a second: {ev:?}");
        // Back above, then low again: the second counts from the new drop.
        f.on_voltage(0, 3.9, 3.7, at(3.6));
        f.on_voltage(0, 3.6, 3.7, at(3.7));
        fresh(4.5, &mut f);
        assert!(f.tick(at(4.5), true, |_| Command::Fresh(v2(0.0, 0.0))).1.is_empty());
        fresh(4.7, &mut f);
        let (_, ev) = f.tick(at(4.7), true, |_| Command::Fresh(v2(0.0, 0.0)));
        assert_eq!(ev, vec![FlightEvent::Landing { robot: 1, why: "battery critical" }]);
        assert_eq!(f.reports()[0].battery_min_v, 3.6);
    }

    #[test]
    fn homing_flies_to_the_pad_at_altitude_then_lands_and_a_stop_streams_nothing() {
        let mut f = airborne();
        f.home_speed_mps = 0.5;
        // Robot 1 flown 0.3 m east of its pad.
        let mut t = 3.0;
        while t < 4.5 {
            t += 0.02;
            f.on_pose(0, P3::new(0.5, 0.5, 0.5), at(t));
            f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(t));
            f.tick(at(t), true, |i| if i == 0 { Command::Fresh(v2(0.2, 0.0)) } else { Command::Fresh(v2(0.0, 0.0)) });
        }
        assert_eq!(f.go_home(0), Some(FlightEvent::Homing { robot: 1 }));
        let mut landing = false;
        let t_home = t;
        while t < 8.0 && !landing {
            t += 0.02;
            f.on_pose(0, P3::new(0.5, 0.5, 0.5), at(t));
            f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(t));
            let (sp, ev) = f.tick(at(t), true, |_| Command::Fresh(v2(1.0, 0.0)));
            landing = ev.contains(&FlightEvent::Landing { robot: 1, why: "home" });
            if !landing {
                let s = sp[0].unwrap();
                assert_eq!(s.pos.z, 0.5, "at its altitude");
                assert!(s.vel.x <= 0.0 && s.vel.x >= -0.5 - 1e-9, "toward the pad, at most 0.5 m/s: {s:?}");
            }
        }
        assert!(landing, "{:?}", f.phase(0));
        assert!(t - t_home < 1.0, "0.2 m of leash at 0.5 m/s: {}", t - t_home);
        f.stop_all();
        let (sp, _) = f.tick(at(t + 0.02), true, |_| Command::Fresh(v2(0.0, 0.0)));
        assert!(sp.iter().all(Option::is_none), "nothing after an emergency stop");
        assert!(f.all_landed());
    }

    #[test]
    fn an_operator_pause_hovers_without_landing_until_resumed() {
        let mut f = airborne();
        assert!(f.hover(0, HoverReason::Operator, at(3.0)).is_some());
        for k in 1..=100 {
            let s = 3.0 + 0.05 * k as f64;
            f.on_pose(0, P3::new(0.5, 0.5, 0.5), at(s));
            f.on_pose(1, P3::new(1.5, 0.5, 0.75), at(s));
            let (sp, ev) = f.tick(at(s), true, |_| Command::Fresh(v2(0.2, 0.0)));
            assert!(ev.is_empty(), "{ev:?}");
            assert_eq!(sp[0].unwrap().vel, P3::default());
        }
        assert_eq!(f.resume(0), Some(FlightEvent::Resumed { robot: 1 }));
        assert_eq!(f.phase(0), FlightPhase::Flying);
    }

    #[test]
    fn setpoint_gaps_and_3d_distances_are_measured() {
        let mut f = airborne();
        f.tick(at(3.5), false, |_| Command::NotYet);
        assert!((f.reports()[0].max_setpoint_gap_s - 0.5).abs() < 1e-9, "{:?}", f.reports()[0]);
        // 1.0 m apart horizontally, 0.25 m vertically.
        assert!((f.min_distance_3d_m - (1.0f64 + 0.0625).sqrt()).abs() < 1e-9);
        assert_eq!(f.pairs_closer_than(1.1).len(), 1);
        assert!(f.pairs_closer_than(1.0).is_empty());
    }
}
