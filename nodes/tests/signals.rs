//! A signal that interrupts RustDDS's threads must not stop the participant (vendored RustDDS
//! patch: its event loops returned for good on `EINTR`). Its own test binary, so the signals
//! reach no other test's participants.

use coverage_msgs::geometry_msgs::PoseStamped;
use coverage_nodes::qos;
use coverage_nodes::ros::{context, RosNode};
use futures::StreamExt;
use std::time::Duration;

/// This process's threads whose name starts with `prefix`: (tid, name).
fn threads(prefix: &str) -> Vec<(i32, String)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc/self/task").expect("/proc/self/task").flatten() {
        let name = std::fs::read_to_string(e.path().join("comm")).unwrap_or_default().trim().to_string();
        if let (true, Ok(tid)) = (name.starts_with(prefix), e.file_name().to_string_lossy().parse()) {
            v.push((tid, name));
        }
    }
    v
}

/// True while thread `tid` sleeps in `epoll_wait` (where a signal makes the call fail with EINTR):
/// its kernel wait channel, or where that is hidden, the number of the system call it is in.
fn in_epoll_wait(tid: i32) -> bool {
    let task = format!("/proc/self/task/{tid}");
    if std::fs::read_to_string(format!("{task}/wchan")).is_ok_and(|w| w.contains("epoll")) {
        return true;
    }
    let epoll_calls: &[i64] = if cfg!(target_arch = "x86_64") { &[232, 281, 441] } else { &[22, 441] };
    std::fs::read_to_string(format!("{task}/syscall"))
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|n| n.parse::<i64>().ok()))
        .is_some_and(|n| epoll_calls.contains(&n))
}

fn pose(seq: u32) -> PoseStamped {
    let mut p = PoseStamped::default();
    p.header.stamp.nanosec = seq;
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn participant_keeps_working_after_signals_interrupt_its_threads() {
    // A handled signal (SIGUSR1 would otherwise end the process), as SIGINT/SIGTERM are in the nodes.
    let mut usr1 = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::user_defined1()).unwrap();
    let ctx = context(69).unwrap();
    let mut node = RosNode::new(&ctx, "/", "signal_probe").unwrap();
    let publ = node.publisher::<PoseStamped>("/signal_probe", &qos::stream()).unwrap();
    let sub = node.subscription::<PoseStamped>("/signal_probe", &qos::stream()).unwrap();
    let mut st = Box::pin(sub.async_stream());
    // Publish until the first sample arrives: the reader has matched (a sample sent before that is lost).
    let mut seq = 0;
    let first = loop {
        seq += 1;
        publ.publish(pose(seq)).unwrap();
        if let Ok(Some(Ok((p, _)))) = tokio::time::timeout(Duration::from_millis(200), st.next()).await {
            break p.header.stamp.nanosec;
        }
        assert!(seq < 100, "the probe's own reader never matched its writer");
    };
    assert!(first <= seq);

    // Interrupt each RustDDS thread (event loop and discovery) while it waits in epoll_wait.
    let dds = threads("RustDDS");
    assert!(dds.len() >= 2, "expected RustDDS's event-loop and discovery threads, found {dds:?}");
    for (tid, name) in &dds {
        // Polled: nothing signals "this thread now sleeps in epoll_wait" but its /proc state.
        let mut tries = 0;
        while !in_epoll_wait(*tid) {
            tries += 1;
            assert!(tries < 1000, "thread {name} ({tid}) never waited in epoll_wait");
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        let rc = unsafe {
            libc::syscall(libc::SYS_tgkill, std::process::id() as libc::c_long, *tid as libc::c_long, libc::SIGUSR1)
        };
        assert_eq!(rc, 0, "tgkill {name} ({tid})");
        tokio::time::timeout(Duration::from_secs(5), usr1.recv()).await.expect("SIGUSR1 handled").unwrap();
    }

    // The participant still delivers: a fresh sample goes through writer → event loop → reader.
    let sent = seq + 1000;
    publ.publish(pose(sent)).unwrap();
    let got = loop {
        match tokio::time::timeout(Duration::from_secs(5), st.next()).await {
            Ok(Some(Ok((p, _)))) if p.header.stamp.nanosec == sent => break Some(sent),
            Ok(Some(_)) => continue, // an earlier sample of the matching phase
            _ => break None,
        }
    };
    assert_eq!(got, Some(sent), "no sample after the signals: a RustDDS event loop stopped");
    for (tid, name) in &dds {
        assert!(std::path::Path::new(&format!("/proc/self/task/{tid}")).exists(), "thread {name} ({tid}) exited");
    }
    drop(st);
    drop((publ, sub));
    node.shutdown().await;
    drop(ctx);
}
