//! A bounded parallel map over an iterator, for long run lists: worker threads take the items in
//! the iterator's order and hand every result to one sink on the calling thread, either as the
//! results finish or in the items' order. At most `window` results are being computed or waiting
//! for the sink at any time, so memory stays bounded however long the iterator is (a `collect`
//! over a parallel iterator keeps every result).

use std::collections::BTreeMap;
use std::sync::{mpsc, Condvar, Mutex, PoisonError};

/// The order in which [`stream`]'s sink sees the results.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// In the order of the items (results that finish early wait, within the window).
    Items,
    /// As they finish.
    Finished,
}

struct State<I> {
    items: I,
    /// Items taken so far.
    taken: usize,
    /// Results handed to the sink so far.
    sunk: usize,
    stop: bool,
}

/// Sets `stop` when a worker unwinds, so that no other worker waits for its result for ever.
struct StopOnPanic<'a, I> {
    state: &'a Mutex<State<I>>,
    room: &'a Condvar,
}

impl<I> Drop for StopOnPanic<'_, I> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.state.lock().unwrap_or_else(PoisonError::into_inner).stop = true;
            self.room.notify_all();
        }
    }
}

/// Runs `work` on every item on `threads` threads and passes each result to `sink` on the
/// calling thread, in `order`. At most `window` (at least `threads`) items are taken and not yet
/// sunk at any time. The items are taken in the iterator's order (its `next` runs under a lock,
/// so it may keep state). The first error of `sink` stops taking items; it is returned once the
/// items in progress have finished (their results are dropped). A panic in `work` is propagated
/// after the other workers have stopped.
pub fn stream<T, R, E>(
    items: impl Iterator<Item = T> + Send,
    threads: usize,
    window: usize,
    order: Order,
    work: &(dyn Fn(T) -> R + Sync),
    sink: &mut dyn FnMut(R) -> Result<(), E>,
) -> Result<(), E>
where
    T: Send,
    R: Send,
{
    let threads = threads.max(1);
    let window = window.max(threads);
    let state = Mutex::new(State { items, taken: 0, sunk: 0, stop: false });
    let room = Condvar::new();
    let (tx, rx) = mpsc::channel::<(usize, R)>();
    std::thread::scope(|s| {
        let mut workers = Vec::with_capacity(threads);
        for _ in 0..threads {
            let tx = tx.clone();
            let (state, room) = (&state, &room);
            workers.push(s.spawn(move || {
                let _guard = StopOnPanic { state, room };
                loop {
                    let (i, item) = {
                        let mut g = state.lock().unwrap_or_else(PoisonError::into_inner);
                        while !g.stop && g.taken - g.sunk >= window {
                            g = room.wait(g).unwrap_or_else(PoisonError::into_inner);
                        }
                        if g.stop {
                            return;
                        }
                        let Some(item) = g.items.next() else { return };
                        g.taken += 1;
                        (g.taken - 1, item)
                    };
                    let r = work(item);
                    if tx.send((i, r)).is_err() {
                        return;
                    }
                }
            }));
        }
        drop(tx);
        let mut waiting: BTreeMap<usize, R> = BTreeMap::new();
        let mut next = 0;
        let mut result = Ok(());
        let mut hand = |r: R, result: &mut Result<(), E>| {
            if result.is_ok() {
                *result = sink(r);
            }
            let mut g = state.lock().unwrap_or_else(PoisonError::into_inner);
            g.sunk += 1;
            g.stop |= result.is_err();
            room.notify_all();
        };
        // Ends when every worker has ended (each holds a sender).
        for (i, r) in rx.iter() {
            match order {
                Order::Finished => hand(r, &mut result),
                Order::Items => {
                    waiting.insert(i, r);
                    while let Some(r) = waiting.remove(&next) {
                        next += 1;
                        hand(r, &mut result);
                    }
                }
            }
        }
        for w in workers {
            if let Err(panic) = w.join() {
                // The work's own panic, not the scope's generic one.
                std::panic::resume_unwind(panic);
            }
        }
        result
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};

    #[test]
    fn items_order_equals_a_sequential_map_and_the_window_bounds_the_work_in_flight() {
        let (busy, most) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let work = |i: u64| {
            let now = busy.fetch_add(1, SeqCst) + 1;
            most.fetch_max(now, SeqCst);
            // Uneven work, so that results finish out of order.
            let mut x = i;
            for _ in 0..(i % 7) * 20_000 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
            }
            busy.fetch_sub(1, SeqCst);
            (i, x)
        };
        let mut got = Vec::new();
        stream(0..500u64, 3, 5, Order::Items, &work, &mut |r| {
            got.push(r);
            Ok::<(), ()>(())
        })
        .unwrap();
        let want: Vec<(u64, u64)> = (0..500u64).map(work).collect();
        assert_eq!(got, want);
        assert!(most.load(SeqCst) <= 3, "at most one item per thread at a time");
    }

    #[test]
    fn results_waiting_for_the_sink_stay_within_the_window() {
        // Item 0 is slow: every other result must wait for it, but only `window` items are taken.
        let taken = AtomicUsize::new(0);
        let most_ahead = AtomicUsize::new(0);
        let sunk = AtomicUsize::new(0);
        let work = |i: usize| {
            let t = taken.fetch_add(1, SeqCst) + 1;
            most_ahead.fetch_max(t - sunk.load(SeqCst), SeqCst);
            if i == 0 {
                // Hold item 0 until the others have filled the window.
                let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
                while taken.load(SeqCst) < 8 {
                    assert!(std::time::Instant::now() < deadline, "the window never filled");
                    std::thread::yield_now();
                }
            }
            i
        };
        let mut got = Vec::new();
        stream(0..200usize, 4, 8, Order::Items, &work, &mut |r| {
            got.push(r);
            sunk.fetch_add(1, SeqCst);
            Ok::<(), ()>(())
        })
        .unwrap();
        assert_eq!(got, (0..200).collect::<Vec<_>>());
        assert!(most_ahead.load(SeqCst) <= 8, "{} items taken ahead of the sink", most_ahead.load(SeqCst));
    }

    #[test]
    fn finished_order_delivers_every_result_once() {
        let mut got = Vec::new();
        stream(0..1000u32, 2, 4, Order::Finished, &|i| i * 2, &mut |r| {
            got.push(r);
            Ok::<(), ()>(())
        })
        .unwrap();
        got.sort_unstable();
        assert_eq!(got, (0..1000u32).map(|i| i * 2).collect::<Vec<_>>());
    }

    #[test]
    fn a_sink_error_stops_taking_items() {
        let done = AtomicUsize::new(0);
        let work = |i: usize| {
            done.fetch_add(1, SeqCst);
            i
        };
        let r = stream(0..100_000usize, 2, 4, Order::Items, &work, &mut |i| if i == 10 { Err(i) } else { Ok(()) });
        assert_eq!(r, Err(10));
        assert!(done.load(SeqCst) <= 10 + 4 + 2, "{} items ran after the error", done.load(SeqCst));
    }

    #[test]
    #[should_panic(expected = "item 3")]
    fn a_panic_in_the_work_propagates_without_hanging() {
        let work = |i: usize| {
            if i == 3 {
                panic!("item 3");
            }
            i
        };
        let _ = stream(0..1000usize, 2, 2, Order::Items, &work, &mut |_| Ok::<(), ()>(()));
    }
}
