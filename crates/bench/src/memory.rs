//! Resident memory per session: VmRSS of this process before and after
//! creating (and stepping once) many sessions on the in-process server.
//! Everything else the process holds is in both readings, so the difference
//! divided by the count is the cost of one resident session, its share of
//! the store's tables included.

use std::time::Instant;

use tonic::transport::Channel;

use super::BenchError;
use super::report::Memory;
use super::sessions;
use super::workload::CLOSED_LOOP_DT;
use skyhold_control::ControllerKind;

/// VmRSS of this process, bytes.
pub fn rss_bytes() -> std::io::Result<u64> {
    let status = std::fs::read_to_string("/proc/self/status")?;
    status
        .lines()
        .find_map(|line| line.strip_prefix("VmRSS:"))
        .and_then(|rest| rest.trim().strip_suffix("kB"))
        .and_then(|kb| kb.trim().parse::<u64>().ok())
        .map(|kb| kb * 1024)
        .ok_or_else(|| std::io::Error::other("no VmRSS line in /proc/self/status"))
}

/// Creates `count` sessions, steps each once, reads the RSS, then deletes
/// them unless `keep` (with a state directory: to time a restart's restore).
pub async fn measure(
    channel: &Channel,
    count: usize,
    kind: ControllerKind,
    preset: &str,
    batch_size: usize,
    keep: bool,
) -> Result<Memory, BenchError> {
    let ids: Vec<String> = (0..count).map(|i| format!("bench-memory-{i}")).collect();
    let rss_before_bytes = rss_bytes()?;
    let started = Instant::now();
    sessions::create(channel, &ids, kind, preset).await?;
    sessions::step_once(channel, &ids, CLOSED_LOOP_DT, batch_size).await?;
    let create_s = started.elapsed().as_secs_f64();
    let rss_after_bytes = rss_bytes()?;
    if !keep {
        sessions::delete(channel, &ids).await;
    }
    Ok(Memory {
        sessions: count,
        rss_before_bytes,
        rss_after_bytes,
        bytes_per_session: rss_after_bytes.saturating_sub(rss_before_bytes) as f64
            / count.max(1) as f64,
        create_s,
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn rss_is_read_and_grows_with_touched_memory() {
        let before = super::rss_bytes().unwrap();
        let block = vec![1u8; 32 << 20];
        let after = super::rss_bytes().unwrap();
        assert!(before > 0);
        assert!(after >= before + (16 << 20), "{before} -> {after}");
        drop(std::hint::black_box(block));
    }
}
