//! Operator commands, the same for every backend (swarm_sim, crazyflie_bridge): the services'
//! names and types ([`EMERGENCY_STOP`], [`LAND`], [`PAUSE`], [`go_home`]), the latched state
//! topic ([`STATE_TOPIC`]) and the pure state machine [`OperatorState`] that turns a request into
//! a state change and the reply. A backend serves the services ([`crate::driver::Io::serve`]),
//! feeds each request to [`OperatorState::apply`], answers with the [`Reply`], publishes
//! [`OperatorState::to_msg`] when it changed, and asks [`OperatorState::action`] what each
//! robot does:
//!
//! | state | robot action |
//! |---|---|
//! | [`Mode::EmergencyStopped`] | [`Action::Stop`] for every robot, for good |
//! | [`Mode::Landing`] | [`Action::Home`] for every robot, for good |
//! | robot in the go-home set | [`Action::Home`], for good |
//! | [`Mode::Paused`] | [`Action::Hold`] until resumed |
//! | [`Mode::Normal`] | [`Action::Follow`] the controllers |
//!
//! An emergency stop is final and overrides everything; landing and going home are final for
//! the robots they concern. Robot numbers are 1-based, as in the topic names.

use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use coverage_msgs::std_msgs::Header;
use std::collections::BTreeSet;

/// `std_srvs/srv/Trigger`: every robot still at once and for good.
pub const EMERGENCY_STOP: &str = "/swarm/emergency_stop";
/// `std_srvs/srv/Trigger`: every robot back to its base, where it stays.
pub const LAND: &str = "/swarm/land";
/// `std_srvs/srv/SetBool`: `data: true` holds every robot in place, `false` resumes.
pub const PAUSE: &str = "/swarm/pause";
/// The table name of [`go_home`].
pub const GO_HOME: &str = "/robot_N/go_home";
/// The operator state, latched (transient-local, keep-last 1), as a
/// `diagnostic_msgs/msg/DiagnosticArray` with one status ([`OperatorState::to_msg`]).
pub const STATE_TOPIC: &str = "/swarm/operator_state";
/// The name of the state's `DiagnosticStatus`.
pub const STATE_NAME: &str = "operator";

/// `/robot_N/go_home` (`std_srvs/srv/Trigger`): robot N alone back to its base.
pub fn go_home(robot: usize) -> String {
    format!("/robot_{robot}/go_home")
}

/// The swarm-wide operator mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub enum Mode {
    /// The controllers drive the robots.
    #[default]
    Normal,
    /// Every robot holds still until resumed.
    Paused,
    /// Every robot returns to its base and stays there.
    Landing,
    /// Every robot is still for good.
    EmergencyStopped,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Normal => "normal",
            Mode::Paused => "paused",
            Mode::Landing => "landing",
            Mode::EmergencyStopped => "emergency_stopped",
        }
    }
}

/// One operator request, as received on its service.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Request {
    EmergencyStop,
    Land,
    /// `true`: pause; `false`: resume.
    Pause(bool),
    /// Robot N (1-based) returns to its base.
    GoHome(usize),
}

impl Request {
    /// The service this request came on.
    pub fn service(self) -> String {
        match self {
            Request::EmergencyStop => EMERGENCY_STOP.to_owned(),
            Request::Land => LAND.to_owned(),
            Request::Pause(_) => PAUSE.to_owned(),
            Request::GoHome(n) => go_home(n),
        }
    }
}

/// What a robot does under the operator state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// Fly the controller's command.
    Follow,
    /// Zero command, until resumed.
    Hold,
    /// Return to its base and stay there.
    Home,
    /// Zero command for good.
    Stop,
}

/// The answer to a request: the `success` and `message` of its std_srvs response; `changed`
/// when the state changed (the backend publishes it and acts).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Reply {
    pub success: bool,
    pub message: String,
    pub changed: bool,
}

impl Reply {
    fn done(message: impl Into<String>) -> Reply {
        Reply { success: true, message: message.into(), changed: true }
    }
    fn same(message: impl Into<String>) -> Reply {
        Reply { success: true, message: message.into(), changed: false }
    }
    fn refused(message: impl Into<String>) -> Reply {
        Reply { success: false, message: message.into(), changed: false }
    }

    pub fn trigger(&self) -> coverage_msgs::std_srvs::TriggerResponse {
        coverage_msgs::std_srvs::TriggerResponse::new(self.success, self.message.clone())
    }

    pub fn set_bool(&self) -> coverage_msgs::std_srvs::SetBoolResponse {
        coverage_msgs::std_srvs::SetBoolResponse::new(self.success, self.message.clone())
    }
}

/// The operator state of a swarm of `robots` robots.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OperatorState {
    pub mode: Mode,
    /// Robots (1-based) sent home by `/robot_N/go_home`.
    pub going_home: BTreeSet<usize>,
    /// Robots (1-based) the backend took out of the mission (a vehicle landed for a fault, or
    /// one that did not take off): with `adaptive.reallocation` the allocator re-plans without
    /// them, as without the robots going home.
    pub out_of_service: BTreeSet<usize>,
    robots: usize,
}

impl OperatorState {
    pub fn new(robots: usize) -> OperatorState {
        OperatorState { mode: Mode::Normal, going_home: BTreeSet::new(), out_of_service: BTreeSet::new(), robots }
    }

    pub fn robots(&self) -> usize {
        self.robots
    }

    /// What robot `robot` (1-based) does.
    pub fn action(&self, robot: usize) -> Action {
        match self.mode {
            Mode::EmergencyStopped => Action::Stop,
            Mode::Landing => Action::Home,
            _ if self.going_home.contains(&robot) => Action::Home,
            Mode::Paused => Action::Hold,
            Mode::Normal => Action::Follow,
        }
    }

    /// Whether every robot follows its controller (nothing to override).
    pub fn is_normal(&self) -> bool {
        self.mode == Mode::Normal && self.going_home.is_empty()
    }

    /// The backend took robot `robot` (1-based) out of the mission; true if that is news.
    pub fn take_out(&mut self, robot: usize) -> bool {
        (1..=self.robots).contains(&robot) && self.out_of_service.insert(robot)
    }

    /// The robots (1-based) that leave the mission: going home or out of service.
    pub fn leaving(&self) -> BTreeSet<usize> {
        self.going_home.union(&self.out_of_service).copied().collect()
    }

    /// Applies `req`: the state change and the reply that says what was done.
    pub fn apply(&mut self, req: Request) -> Reply {
        use Mode::*;
        let stopped = "emergency-stopped: every robot stays still until the run ends";
        match (req, self.mode) {
            (Request::EmergencyStop, EmergencyStopped) => Reply::same("already emergency-stopped"),
            (Request::EmergencyStop, _) => {
                self.mode = EmergencyStopped;
                Reply::done("emergency stop: every robot holds still with a zero command until the run ends")
            }
            (_, EmergencyStopped) => Reply::refused(stopped),
            (Request::Land, Landing) => Reply::same("already landing"),
            (Request::Land, _) => {
                self.mode = Landing;
                Reply::done("landing: every robot returns to its base and stays there")
            }
            (Request::Pause(_), Landing) => Reply::refused("landing: pause and resume do not apply"),
            (Request::Pause(true), Paused) => Reply::same("already paused"),
            (Request::Pause(true), _) => {
                self.mode = Paused;
                Reply::done("paused: every robot holds in place until resumed (data: false)")
            }
            (Request::Pause(false), Paused) => {
                self.mode = Normal;
                Reply::done("resumed: the controllers drive the robots")
            }
            (Request::Pause(false), _) => Reply::same("not paused: nothing to resume"),
            (Request::GoHome(n), _) if n == 0 || n > self.robots => {
                Reply::refused(format!("robot {n}: no such robot (1..={})", self.robots))
            }
            (Request::GoHome(_), Landing) => Reply::same("landing: every robot already returns to its base"),
            (Request::GoHome(n), _) => {
                if self.going_home.insert(n) {
                    Reply::done(format!("robot {n} returns to its base and stays there"))
                } else {
                    Reply::same(format!("robot {n} already returns to its base"))
                }
            }
        }
    }

    /// The state as its latched message: one `DiagnosticStatus` named [`STATE_NAME`], level OK
    /// (normal), WARN (paused, landing, robots going home) or ERROR (emergency-stopped), the
    /// mode as its message, and the values `mode` and `going_home` (comma-separated robot
    /// numbers).
    pub fn to_msg(&self, stamp: Time) -> DiagnosticArray {
        let level = match self.mode {
            Mode::EmergencyStopped => DiagnosticStatus::ERROR,
            Mode::Normal if self.going_home.is_empty() && self.out_of_service.is_empty() => DiagnosticStatus::OK,
            _ => DiagnosticStatus::WARN,
        };
        let list = |s: &BTreeSet<usize>| s.iter().map(usize::to_string).collect::<Vec<_>>().join(",");
        DiagnosticArray {
            header: Header::new(stamp, ""),
            status: vec![DiagnosticStatus {
                level,
                name: STATE_NAME.into(),
                message: self.mode.as_str().into(),
                hardware_id: String::new(),
                values: vec![
                    KeyValue::new("mode", self.mode.as_str()),
                    KeyValue::new("going_home", list(&self.going_home)),
                    KeyValue::new("out_of_service", list(&self.out_of_service)),
                ],
            }],
        }
    }

    /// A log line of the state.
    pub fn describe(&self) -> String {
        let mut s = format!("operator state: {}", self.mode.as_str());
        if !self.going_home.is_empty() {
            s.push_str(&format!(", robots {:?} going home", self.going_home));
        }
        if !self.out_of_service.is_empty() {
            s.push_str(&format!(", robots {:?} out of service", self.out_of_service));
        }
        s
    }
}

/// Why a state message does not say which robots leave.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum StateMsgError {
    #[error("no status named '{STATE_NAME}'")]
    NoStatus,
    #[error("value '{key}': '{value}' is not a list of robot numbers in 1..={robots}")]
    BadList { key: &'static str, value: String, robots: usize },
}

/// The robots (1-based) a state message ([`OperatorState::to_msg`]) says leave the mission:
/// `going_home` and `out_of_service`, each checked against a team of `robots`.
pub fn leaving_of_msg(m: &DiagnosticArray, robots: usize) -> Result<BTreeSet<usize>, StateMsgError> {
    let st = m.status.iter().find(|s| s.name == STATE_NAME).ok_or(StateMsgError::NoStatus)?;
    let mut out = BTreeSet::new();
    for key in ["going_home", "out_of_service"] {
        let Some(kv) = st.values.iter().find(|kv| kv.key == key) else { continue };
        let bad = || StateMsgError::BadList { key, value: kv.value.chars().take(64).collect(), robots };
        for part in kv.value.split(',').filter(|p| !p.is_empty()) {
            let n: usize = part.trim().parse().map_err(|_| bad())?;
            if !(1..=robots).contains(&n) {
                return Err(bad());
            }
            out.insert(n);
        }
    }
    Ok(out)
}

/// The gain of the way home in swarm_sim, 1/s (the command is this times the distance to the
/// base, clamped to the actuator limit).
pub const HOME_GAIN_PER_S: f64 = 2.0;

/// The distance to its base within which a returning robot holds at zero, m.
pub const HOME_TOLERANCE_M: f64 = 0.05;

/// The command that takes a robot at `pos` to `base`: proportional (`gain`·error, 1/s) clamped
/// to `max_speed` m/s, zero within [`HOME_TOLERANCE_M`].
pub fn home_command(
    pos: coverage_core::geom::Vec2,
    base: coverage_core::geom::Vec2,
    gain: f64,
    max_speed: f64,
) -> coverage_core::geom::Vec2 {
    let e = base - pos;
    let d = e.norm();
    if d <= HOME_TOLERANCE_M {
        return coverage_core::geom::Vec2::new(0.0, 0.0);
    }
    let u = e * gain;
    let s = u.norm();
    if s > max_speed {
        u * (max_speed / s)
    } else {
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn emergency_stop_is_final_and_overrides_everything() {
        let mut s = OperatorState::new(3);
        assert!(s.apply(Request::GoHome(2)).changed);
        assert!(s.apply(Request::Pause(true)).changed);
        let r = s.apply(Request::EmergencyStop);
        assert!(r.success && r.changed, "{r:?}");
        assert!((1..=3).all(|i| s.action(i) == Action::Stop));
        for req in [Request::Land, Request::Pause(false), Request::Pause(true), Request::GoHome(1)] {
            let r = s.apply(req);
            assert!(!r.success && !r.changed, "{req:?}: {r:?}");
        }
        let again = s.apply(Request::EmergencyStop);
        assert!(again.success && !again.changed);
        assert_eq!(s.mode, Mode::EmergencyStopped);
    }

    #[test]
    fn pause_holds_until_resumed_and_go_home_wins_over_pause() {
        let mut s = OperatorState::new(2);
        assert!(s.is_normal());
        let r = s.apply(Request::Pause(false));
        assert!(r.success && !r.changed, "resume while running is a no-op: {r:?}");
        assert!(s.apply(Request::Pause(true)).changed);
        assert_eq!((s.action(1), s.action(2)), (Action::Hold, Action::Hold));
        assert!(!s.apply(Request::Pause(true)).changed);
        assert!(s.apply(Request::GoHome(2)).changed);
        assert_eq!((s.action(1), s.action(2)), (Action::Hold, Action::Home));
        assert!(s.apply(Request::Pause(false)).changed);
        assert_eq!((s.action(1), s.action(2)), (Action::Follow, Action::Home));
        assert!(!s.is_normal());
    }

    #[test]
    fn land_sends_every_robot_home_and_refuses_pause() {
        let mut s = OperatorState::new(2);
        assert!(s.apply(Request::Land).changed);
        assert!((1..=2).all(|i| s.action(i) == Action::Home));
        assert!(!s.apply(Request::Pause(true)).success);
        assert!(s.apply(Request::GoHome(1)).success);
        let r = s.apply(Request::GoHome(3));
        assert!(!r.success && r.message.contains("no such robot"), "{r:?}");
        assert!(!s.apply(Request::GoHome(0)).success);
    }

    #[test]
    fn robots_out_of_service_are_in_the_message_and_read_back_with_those_going_home() {
        let mut s = OperatorState::new(4);
        assert!(s.take_out(2) && !s.take_out(2) && !s.take_out(5) && !s.take_out(0));
        s.apply(Request::GoHome(4));
        let m = s.to_msg(Time::ZERO);
        assert_eq!(m.status[0].level, DiagnosticStatus::WARN);
        assert_eq!(m.status[0].values[2], KeyValue::new("out_of_service", "2"));
        assert_eq!(leaving_of_msg(&m, 4).unwrap(), BTreeSet::from([2, 4]));
        assert_eq!(s.leaving(), BTreeSet::from([2, 4]));
        let mut bad = m.clone();
        bad.status[0].values[2].value = "2,9".into();
        let e = leaving_of_msg(&bad, 4).unwrap_err().to_string();
        assert!(e.contains("out_of_service") && e.contains("1..=4"), "{e}");
        bad.status[0].name = "other".into();
        assert_eq!(leaving_of_msg(&bad, 4), Err(StateMsgError::NoStatus));
    }

    #[test]
    fn the_message_carries_mode_level_and_the_robots_going_home() {
        let mut s = OperatorState::new(4);
        assert_eq!(s.to_msg(Time::ZERO).status[0].level, DiagnosticStatus::OK);
        s.apply(Request::GoHome(3));
        s.apply(Request::GoHome(1));
        let m = s.to_msg(Time::ZERO);
        let st = &m.status[0];
        assert_eq!((st.level, st.name.as_str(), st.message.as_str()), (DiagnosticStatus::WARN, "operator", "normal"));
        assert_eq!(st.values[1], KeyValue::new("going_home", "1,3"));
        s.apply(Request::EmergencyStop);
        assert_eq!(s.to_msg(Time::ZERO).status[0].level, DiagnosticStatus::ERROR);
        assert_eq!(Request::GoHome(2).service(), "/robot_2/go_home");
    }

    #[test]
    fn the_home_command_is_clamped_and_zero_near_the_base() {
        use coverage_core::geom::Vec2;
        let base = Vec2::new(1.0, 1.0);
        let far = home_command(Vec2::new(5.0, 1.0), base, 4.0, 0.5);
        assert!((far.norm() - 0.5).abs() < 1e-12 && far.x < 0.0, "{far:?}");
        let near = home_command(Vec2::new(1.1, 1.0), base, 2.0, 0.5);
        assert!((near.x + 0.2).abs() < 1e-12, "proportional below the limit: {near:?}");
        assert_eq!(home_command(Vec2::new(1.04, 1.0), base, 2.0, 0.5), Vec2::new(0.0, 0.0));
    }
}
