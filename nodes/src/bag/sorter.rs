//! Puts a run's messages into the bag's canonical order, whatever order they arrive in.
//!
//! Every message is filed under a step: the step its stamp names (every message of the graph is
//! stamped with a step's sim time), or, for a stamp that is not a step of the run (assignments
//! stamped with wall time), the newest step seen so far (0 before the run). In a step, messages
//! go in [`Rec`] order, robots and regions by id, then in arrival order (a topic has one writer,
//! whose order DDS keeps). The log time of a message is its step's sim time.
//!
//! A sample equal to the topic's previous one (same step, same bytes) is a re-send (start-up,
//! a lockstep wait, the final step) and is dropped.
//!
//! When a step is written depends on the mode:
//! - [`Flush::Schedule`] (lockstep): once every scheduled message of it and of the next
//!   [`MARGIN`] steps is in (or the run's last step is complete), so the few unscheduled
//!   messages that come just after their step (a density grid) are still put in their place. A
//!   step still incomplete when [`GIVE_UP`] later steps are complete is written as it is, its
//!   missing messages counted.
//! - [`Flush::Window`] (real time, where commands may be missing or late): once the newest step
//!   is `w` steps beyond it.
//!
//! A message for a step already written goes out at once, after the newer ones (counted as late).

use super::{Rec, Schedule};
use std::collections::{BTreeMap, BTreeSet, HashMap};

/// Steps after a step that must be complete before it is written.
pub const MARGIN: u64 = 4;
/// Complete steps beyond an incomplete one after which it is written anyway.
pub const GIVE_UP: u64 = 64;

/// When steps are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flush {
    Schedule(Schedule),
    Window(u64),
}

/// Counters of what was not written in its place.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SorterCounts {
    /// Re-sent samples dropped.
    pub duplicates: u64,
    /// Messages that came after their step had been written.
    pub late: u64,
    /// Scheduled messages that never came.
    pub missing: u64,
    /// Steps written incomplete.
    pub incomplete_steps: u64,
}

/// A message ready for the bag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Sorted {
    pub rec: Rec,
    pub step: u64,
    pub payload: Vec<u8>,
}

/// The reorder buffer.
pub struct Sorter {
    flush: Flush,
    recs: Vec<Rec>,
    /// (step, topic, arrival) → payload.
    buf: BTreeMap<(u64, Rec, u64), Vec<u8>>,
    /// The scheduled topics with a message in, per step not yet written (a second, different
    /// message of a topic at a step, e.g. a controller's zero command when its inputs went stale,
    /// is written but does not stand in for another topic's).
    arrived: BTreeMap<u64, BTreeSet<Rec>>,
    last: HashMap<Rec, (u64, Vec<u8>)>,
    /// The next step to write.
    next: u64,
    newest: u64,
    seq: u64,
    /// Every scheduled message of the steps below this is in (or was given up).
    complete_below: u64,
    pub counts: SorterCounts,
}

impl Sorter {
    /// `recs`: the recorded topics (what the schedule counts).
    pub fn new(flush: Flush, recs: Vec<Rec>) -> Sorter {
        Sorter {
            flush,
            recs,
            buf: BTreeMap::new(),
            arrived: BTreeMap::new(),
            last: HashMap::new(),
            next: 0,
            newest: 0,
            seq: 0,
            complete_below: 0,
            counts: SorterCounts::default(),
        }
    }

    /// The newest step any message named.
    pub fn newest(&self) -> u64 {
        self.newest
    }

    /// The steps written so far (every step below this).
    pub fn written_below(&self) -> u64 {
        self.next
    }

    /// Every scheduled message of the steps below this is in (or was given up); in
    /// [`Flush::Window`] mode, the steps written.
    pub fn complete_below(&self) -> u64 {
        match self.flush {
            Flush::Schedule(_) => self.complete_below.max(self.next),
            Flush::Window(_) => self.next,
        }
    }

    /// Takes one message (`step`: the step its stamp names, None if it names none) and returns
    /// what can be written now, in order.
    pub fn push(&mut self, rec: Rec, step: Option<u64>, payload: Vec<u8>) -> Vec<Sorted> {
        let last_step = match self.flush {
            Flush::Schedule(s) => s.steps,
            Flush::Window(_) => u64::MAX,
        };
        let step = match step {
            Some(k) if k <= last_step => k,
            _ => self.newest,
        };
        if let Some((k, p)) = self.last.get(&rec) {
            if *k == step && *p == payload {
                self.counts.duplicates += 1;
                return Vec::new();
            }
        }
        self.last.insert(rec, (step, payload.clone()));
        self.newest = self.newest.max(step);
        if step < self.next {
            self.counts.late += 1;
            return vec![Sorted { rec, step, payload }];
        }
        if let Flush::Schedule(s) = self.flush {
            if rec.scheduled() && s.expects(rec, step) {
                self.arrived.entry(step).or_default().insert(rec);
            }
        }
        self.seq += 1;
        self.buf.insert((step, rec, self.seq), payload);
        self.ready(false)
    }

    /// Everything still buffered, in order (the run ended), counting what never came.
    pub fn drain(&mut self) -> Vec<Sorted> {
        self.ready(true)
    }

    fn complete(&self, s: &Schedule, k: u64) -> bool {
        self.arrived.get(&k).map_or(0, BTreeSet::len) >= s.count(k, &self.recs)
    }

    /// Writes out the steps that may go.
    fn ready(&mut self, all: bool) -> Vec<Sorted> {
        let upto: Option<u64> = if all {
            self.buf.keys().next_back().map(|k| k.0)
        } else {
            match self.flush {
                Flush::Window(w) => self.newest.checked_sub(w),
                Flush::Schedule(s) => {
                    // The longest run of complete steps from `next`.
                    let mut c = self.next;
                    while c <= s.steps && self.complete(&s, c) {
                        c += 1;
                    }
                    self.complete_below = c;
                    // c is the first incomplete step (or s.steps + 1).
                    if c > s.steps {
                        Some(s.steps)
                    } else if self.newest >= c + GIVE_UP && (c + 1..=c + GIVE_UP).all(|k| self.complete(&s, k)) {
                        // Step c lost something for good.
                        Some(c)
                    } else {
                        c.checked_sub(MARGIN + 1)
                    }
                }
            }
        };
        let Some(upto) = upto else { return Vec::new() };
        if upto < self.next {
            return Vec::new();
        }
        if let Flush::Schedule(s) = self.flush {
            for k in self.next..=upto.min(s.steps) {
                let want = s.count(k, &self.recs);
                let got = self.arrived.get(&k).map_or(0, BTreeSet::len);
                if got < want {
                    self.counts.missing += (want - got) as u64;
                    self.counts.incomplete_steps += 1;
                }
            }
        }
        let rest = self.buf.split_off(&(upto + 1, Rec::Assignments, 0));
        let out = std::mem::replace(&mut self.buf, rest);
        self.arrived = self.arrived.split_off(&(upto + 1));
        self.next = upto + 1;
        out.into_iter().map(|((step, rec, _), payload)| Sorted { rec, step, payload }).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schedule(steps: u64) -> Schedule {
        Schedule {
            robots: 2,
            regions: 1,
            steps,
            clock_every: 1,
            status_every: 2,
            diagnostics_every: None,
            battery_every: None,
        }
    }

    /// Every scheduled message of step k for 2 robots and 1 region.
    fn step_msgs(s: &Schedule, k: u64) -> Vec<Rec> {
        crate::bag::recorded(2, 1, false).into_iter().filter(|r| s.expects(*r, k)).collect()
    }

    #[test]
    fn any_arrival_order_gives_the_same_bag_order() {
        let s = schedule(12);
        let mut all: Vec<(Rec, u64)> = vec![(Rec::Assignments, 0)];
        for k in 0..=s.steps {
            all.extend(step_msgs(&s, k).into_iter().map(|r| (r, k)));
            if k == 6 {
                // A density grid of step 5 comes a step late.
                all.push((Rec::Grid(0), 5));
            }
        }
        let run = |order: &[(Rec, u64)]| {
            let mut so = Sorter::new(Flush::Schedule(s), crate::bag::recorded(2, 1, false));
            let mut out = Vec::new();
            for (r, k) in order {
                out.extend(so.push(*r, Some(*k), vec![*k as u8]));
            }
            out.extend(so.drain());
            (out, so.counts.clone())
        };
        let (a, ca) = run(&all);
        // Reversed within every window of 3 messages, and every step's poses re-sent.
        let shuffled: Vec<(Rec, u64)> = all
            .chunks(3)
            .flat_map(|c| c.iter().rev().copied())
            .flat_map(|m| if m.0 == Rec::Poses { vec![m, m] } else { vec![m] })
            .collect();
        let (b, cb) = run(&shuffled);
        assert_eq!(a, b);
        assert_eq!((ca.late, ca.missing, cb.late, cb.missing), (0, 0, 0, 0));
        assert!(cb.duplicates >= 1, "{cb:?}");
        // Bag order: by step, then topic order.
        let keys: Vec<(u64, Rec)> = a.iter().map(|m| (m.step, m.rec)).collect();
        assert!(keys.windows(2).all(|w| w[0] <= w[1]), "{keys:?}");
        assert_eq!(keys[0], (0, Rec::Assignments));
        assert_eq!(a.len(), all.len());
    }

    #[test]
    fn steps_wait_for_their_messages_then_give_up_on_lost_ones() {
        let s = schedule(200);
        let mut so = Sorter::new(Flush::Schedule(s), crate::bag::recorded(2, 1, false));
        let mut written = Vec::new();
        for k in 0..=s.steps {
            for r in step_msgs(&s, k) {
                // Robot 2's command of step 3 is lost.
                if !(k == 3 && r == Rec::Cmd(1)) {
                    written.extend(so.push(r, Some(k), vec![1]));
                }
            }
            if k == 3 + GIVE_UP - 1 {
                assert!(written.is_empty(), "nothing goes before step 3 is given up");
            }
        }
        written.extend(so.drain());
        assert_eq!(so.counts.missing, 1);
        assert_eq!(so.counts.incomplete_steps, 1);
        assert!(written.windows(2).all(|w| w[0].step <= w[1].step));
        // A message of a written step goes out at once, counted late.
        let late = so.push(Rec::Cmd(1), Some(3), vec![2]);
        assert_eq!(late.len(), 1);
        assert_eq!(so.counts.late, 1);
    }

    #[test]
    fn stamps_that_are_no_step_of_the_run_file_under_the_newest_step() {
        let mut so = Sorter::new(Flush::Window(2), crate::bag::recorded(1, 1, false));
        assert!(so.push(Rec::Assignments, None, vec![0]).is_empty());
        assert!(so.push(Rec::Poses, Some(1), vec![1]).is_empty());
        let out = so.push(Rec::Poses, Some(3), vec![3]);
        assert_eq!(out.iter().map(|m| (m.step, m.rec)).collect::<Vec<_>>(), [(0, Rec::Assignments), (1, Rec::Poses)]);
        let out = so.push(Rec::Assignments, None, vec![9]);
        assert!(out.is_empty());
        let rest = so.drain();
        assert_eq!(rest.iter().map(|m| (m.step, m.rec)).collect::<Vec<_>>(), [(3, Rec::Assignments), (3, Rec::Poses)]);
    }
}
