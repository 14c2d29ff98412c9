//! CPU time of this process, split by thread role.
//!
//! The bench names its threads: the in-process servers run on a runtime
//! whose threads are `sk-server*` (and the control server's batch threads,
//! `skyhold-batch*`), the load generator on `sk-client*` plus
//! the main thread, and the open-loop pacer on `sk-pacer`. Each thread's
//! on-CPU time comes from `/proc/self/task/<tid>/schedstat` (ns), or from
//! `utime + stime` in `.../stat` (clock ticks of 10 ms) where schedstat is
//! missing. A thread's role is the prefix of its name; anything else
//! (tokio blocking threads, the allocator) counts as `other`.

use std::collections::HashMap;
use std::fs;
use std::time::{Duration, Instant};

use skyhold_server::session::BATCH_THREAD;

/// Linux reports `/proc` tick counts in USER_HZ, which is 100 on every
/// architecture this runs on.
const TICKS_PER_SECOND: u64 = 100;

/// Thread-name prefixes of the bench's roles.
pub const SERVER_THREAD: &str = "sk-server";
pub const CLIENT_THREAD: &str = "sk-client";
pub const PACER_THREAD: &str = "sk-pacer";

/// On-CPU time per thread at one instant.
#[derive(Debug, Clone)]
pub struct CpuSnapshot {
    at: Instant,
    /// tid -> (thread name, on-CPU ns).
    threads: HashMap<u32, (String, u64)>,
    process_ns: u64,
}

/// CPU used between two snapshots, in percent of one core.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct CpuUsage {
    /// Threads of the in-process servers; `None` when the server is external.
    pub server_pct: Option<f64>,
    /// The load generator: client runtime, pacer and main thread.
    pub client_pct: f64,
    /// The whole process.
    pub process_pct: f64,
}

fn read_thread(tid: u32) -> Option<(String, u64)> {
    let base = format!("/proc/self/task/{tid}");
    let name = fs::read_to_string(format!("{base}/comm"))
        .ok()?
        .trim_end()
        .to_string();
    let ns = fs::read_to_string(format!("{base}/schedstat"))
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .filter(|&ns| ns > 0)
        .or_else(|| {
            stat_ticks(&fs::read_to_string(format!("{base}/stat")).ok()?).map(ticks_to_ns)
        })?;
    Some((name, ns))
}

/// `utime + stime` of a `/proc/.../stat` line (fields 14 and 15, counted
/// after the parenthesised command name, which may contain spaces).
fn stat_ticks(stat: &str) -> Option<u64> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // `rest` starts at field 3 (state), so utime (14) is index 11.
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some(utime + stime)
}

fn ticks_to_ns(ticks: u64) -> u64 {
    ticks * (1_000_000_000 / TICKS_PER_SECOND)
}

impl CpuSnapshot {
    pub fn take() -> Self {
        let at = Instant::now();
        let mut threads = HashMap::new();
        if let Ok(entries) = fs::read_dir("/proc/self/task") {
            for entry in entries.flatten() {
                let tid = entry
                    .file_name()
                    .to_str()
                    .and_then(|s| s.parse::<u32>().ok());
                if let Some((tid, thread)) = tid.and_then(|tid| Some((tid, read_thread(tid)?))) {
                    threads.insert(tid, thread);
                }
            }
        }
        // The process line also counts threads that have exited.
        let process_ns = fs::read_to_string("/proc/self/stat")
            .ok()
            .and_then(|s| stat_ticks(&s))
            .map_or(0, ticks_to_ns);
        Self {
            at,
            threads,
            process_ns,
        }
    }

    /// CPU used from `self` to `later`. `server_in_process` says whether
    /// `sk-server` threads exist to be counted.
    pub fn usage_until(&self, later: &CpuSnapshot, server_in_process: bool) -> CpuUsage {
        let wall = later
            .at
            .saturating_duration_since(self.at)
            .max(Duration::from_micros(1))
            .as_nanos() as f64;
        let main_tid = std::process::id();
        let (mut server, mut client) = (0u64, 0u64);
        for (tid, (name, ns)) in &later.threads {
            let before = self.threads.get(tid).map_or(0, |(_, ns)| *ns);
            let used = ns.saturating_sub(before);
            if name.starts_with(SERVER_THREAD) || name.starts_with(BATCH_THREAD) {
                server += used;
            } else if name.starts_with(CLIENT_THREAD)
                || name.starts_with(PACER_THREAD)
                || *tid == main_tid
            {
                client += used;
            }
        }
        let pct = |ns: u64| ns as f64 / wall * 100.0;
        CpuUsage {
            server_pct: server_in_process.then(|| pct(server)),
            client_pct: pct(client),
            process_pct: pct(later.process_ns.saturating_sub(self.process_ns)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_ticks_skips_a_command_name_with_spaces() {
        let line = "42 (sk client 1) S 1 2 3 4 5 6 7 8 9 10 250 30 0 0 20 0";
        assert_eq!(stat_ticks(line), Some(280));
    }

    #[test]
    fn a_busy_thread_is_counted_as_client_time() {
        let before = CpuSnapshot::take();
        let handle = std::thread::Builder::new()
            .name(format!("{CLIENT_THREAD}-t"))
            .spawn(|| {
                let start = Instant::now();
                let mut x = 0u64;
                while start.elapsed() < Duration::from_millis(60) {
                    x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(7));
                }
                x
            })
            .unwrap();
        // Sample while the thread is alive: an exited thread leaves /proc/self/task.
        std::thread::sleep(Duration::from_millis(50));
        let after = CpuSnapshot::take();
        handle.join().unwrap();
        let usage = before.usage_until(&after, false);
        assert!(usage.client_pct > 0.0, "{usage:?}");
        assert_eq!(usage.server_pct, None);
    }
}
