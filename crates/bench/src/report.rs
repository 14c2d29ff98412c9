//! The records of a bench invocation: one per mode run, as a table and as JSON.

use std::fmt::Write as _;

use hdrhistogram::Histogram;
use serde::Serialize;

use super::cpu::CpuUsage;
use super::mode::Mode;

/// Latency percentiles of one run, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Latency {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub mean: f64,
}

impl Latency {
    /// From a histogram of nanoseconds.
    pub fn from_ns(h: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / 1000.0;
        Self {
            p50: us(h.value_at_quantile(0.50)),
            p90: us(h.value_at_quantile(0.90)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
            mean: h.mean() / 1000.0,
        }
    }
}

/// A control run divided by its echo twin from the same invocation.
/// Latency ratios above 1 and a throughput ratio below 1 are the cost of
/// the control service over the bare transport.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ratio {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub throughput: f64,
}

/// CPU time per session-step, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CpuPerStep {
    /// `None` when the server is external.
    pub server: Option<f64>,
    pub client: f64,
}

impl CpuPerStep {
    pub fn new(cpu: &CpuUsage, steps_per_s: f64) -> Option<Self> {
        // percent of a core / steps per second = core-seconds per step.
        let per_step = |pct: f64| pct / 100.0 / steps_per_s * 1e6;
        (steps_per_s > 0.0).then(|| Self {
            server: cpu.server_pct.map(per_step),
            client: per_step(cpu.client_pct),
        })
    }
}

/// Resident memory of many sessions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Memory {
    pub sessions: usize,
    pub rss_before_bytes: u64,
    pub rss_after_bytes: u64,
    pub bytes_per_session: f64,
    /// Seconds spent creating (and stepping once) every session.
    pub create_s: f64,
}

/// One mode run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Record {
    pub mode: String,
    /// `control` or `echo`.
    pub service: String,
    pub controller: String,
    pub sessions: usize,
    pub streams: usize,
    pub connections: usize,
    pub batch_size: usize,
    /// The response view: `commands` for batch runs with `--view commands`,
    /// `full` otherwise.
    pub view: String,
    /// Steps per second per session; 0 for closed loop.
    pub rate_hz: f64,
    pub warmup_s: f64,
    pub duration_s: f64,
    /// Session-steps answered per second (a batch of N counts N).
    pub throughput_steps_per_s: f64,
    /// Messages (calls, stream messages, batches) answered per second.
    pub throughput_messages_per_s: f64,
    pub steps: u64,
    pub messages: u64,
    pub errors: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_error: Option<String>,
    /// Open loop: slots the units could not send on time and skipped.
    pub skipped_slots: u64,
    /// Round trip of one message, µs, corrected for coordinated omission in open loop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_us: Option<Latency>,
    pub cpu: CpuUsage,
    /// CPU time per session-step, µs: the cost that stays put when a shared
    /// machine gives the bench less of its cores.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_us_per_step: Option<CpuPerStep>,
    /// The echo run this one is compared to, and the ratios.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_to_echo: Option<Ratio>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub memory: Option<Memory>,
}

/// Fills `baseline` and `ratio_to_echo` of each control run that has an echo
/// twin (same RPC shape) among `records`.
pub fn attach_ratios(records: &mut [Record], modes: &[Mode]) {
    for i in 0..records.len() {
        let Mode::Control(form) = modes[i] else {
            continue;
        };
        let Some(j) = modes.iter().position(|m| *m == Mode::Echo(form)) else {
            continue;
        };
        let (Some(own), Some(echo)) = (records[i].latency_us, records[j].latency_us) else {
            continue;
        };
        let echo_throughput = records[j].throughput_steps_per_s;
        let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
        records[i].baseline = Some(records[j].mode.clone());
        records[i].ratio_to_echo = Some(Ratio {
            p50: ratio(own.p50, echo.p50),
            p90: ratio(own.p90, echo.p90),
            p99: ratio(own.p99, echo.p99),
            p999: ratio(own.p999, echo.p999),
            throughput: ratio(records[i].throughput_steps_per_s, echo_throughput),
        });
    }
}

fn pct(value: Option<f64>) -> String {
    value.map_or_else(|| "-".to_string(), |v| format!("{v:.0}%"))
}

/// A fixed-width table of every record, for the terminal and the docs.
pub fn table(records: &[Record]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<14} {:<8} {:>8} {:>7} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>7} {:>7} {:>10} {:>8} {:>9}",
        "mode",
        "view",
        "sessions",
        "streams",
        "rate",
        "p50 us",
        "p90 us",
        "p99 us",
        "p99.9 us",
        "max us",
        "steps/s",
        "srv cpu",
        "cli cpu",
        "srv us/step",
        "p50/echo",
        "tput/echo"
    );
    for r in records {
        if let Some(m) = &r.memory {
            let _ = writeln!(
                out,
                "{:<14} {:<8} {:>8} RSS {:.1} MiB -> {:.1} MiB: {:.0} bytes per session (created in {:.1} s)",
                r.mode,
                r.view,
                m.sessions,
                m.rss_before_bytes as f64 / 1048576.0,
                m.rss_after_bytes as f64 / 1048576.0,
                m.bytes_per_session,
                m.create_s
            );
            continue;
        }
        let Some(l) = r.latency_us else { continue };
        let rate = if r.rate_hz > 0.0 {
            format!("{}", r.rate_hz)
        } else {
            "closed".to_string()
        };
        let (p50_ratio, tput_ratio) = r
            .ratio_to_echo
            .map_or(("-".to_string(), "-".to_string()), |x| {
                (format!("{:.2}x", x.p50), format!("{:.2}x", x.throughput))
            });
        let _ = writeln!(
            out,
            "{:<14} {:<8} {:>8} {:>7} {:>6} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.0} {:>7} {:>7} {:>10} {:>8} {:>9}",
            r.mode,
            r.view,
            r.sessions,
            r.streams,
            rate,
            l.p50,
            l.p90,
            l.p99,
            l.p999,
            l.max,
            r.throughput_steps_per_s,
            pct(r.cpu.server_pct),
            pct(Some(r.cpu.client_pct)),
            r.cpu_us_per_step
                .and_then(|c| c.server)
                .map_or_else(|| "-".to_string(), |us| format!("{us:.2}")),
            p50_ratio,
            tput_ratio
        );
        if r.errors > 0 {
            let _ = writeln!(
                out,
                "{:<14} {} errors; first: {}",
                "",
                r.errors,
                r.first_error.as_deref().unwrap_or("?")
            );
        }
    }
    out
}
