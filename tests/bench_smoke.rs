//! `skyhold bench` end to end for a fraction of a second per mode: the real
//! binary, the in-process control and echo servers on 127.0.0.1:0, and the
//! JSON records it writes. Checks shape and counts, never timings.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn json_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "skyhold-bench-smoke-{}-{name}.json",
        std::process::id()
    ))
}

/// Runs `skyhold bench` with `args` and returns its JSON records.
fn bench(name: &str, args: &[&str]) -> Vec<Value> {
    let path = json_path(name);
    let output = Command::new(env!("CARGO_BIN_EXE_skyhold"))
        .arg("bench")
        .args(args)
        .arg("--json")
        .arg(&path)
        .output()
        .expect("skyhold runs");
    assert!(
        output.status.success(),
        "skyhold bench {args:?} failed\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    let table = String::from_utf8_lossy(&output.stdout);
    assert!(table.starts_with("mode"), "table header missing:\n{table}");
    let text = std::fs::read_to_string(&path).expect("JSON written");
    std::fs::remove_file(&path).ok();
    match serde_json::from_str(&text).expect("valid JSON") {
        Value::Array(records) => records,
        other => panic!("expected an array of records, got {other}"),
    }
}

fn number(record: &Value, key: &str) -> f64 {
    record[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing or not a number in {record}"))
}

/// Every load record: the documented fields, positive counts, ordered percentiles.
fn check_load_record(record: &Value, expected_rate: f64) {
    let mode = record["mode"].as_str().expect("mode");
    assert_eq!(number(record, "rate_hz"), expected_rate, "{mode}");
    assert!(number(record, "sessions") >= 1.0, "{mode}");
    assert!(
        number(record, "throughput_steps_per_s") > 0.0,
        "{mode}: {record}"
    );
    assert!(
        number(record, "steps") > 0.0 && number(record, "messages") > 0.0,
        "{mode}: {record}"
    );
    assert_eq!(number(record, "errors"), 0.0, "{mode}: {record}");
    let latency = &record["latency_us"];
    let p: Vec<f64> = ["p50", "p90", "p99", "p999", "max"]
        .iter()
        .map(|k| number(latency, k))
        .collect();
    assert!(p[0] > 0.0, "{mode}: {latency}");
    assert!(
        p.windows(2).all(|w| w[0] <= w[1]),
        "{mode}: percentiles out of order: {latency}"
    );
    assert!(number(&record["cpu"], "client_pct") >= 0.0);
    assert!(
        number(&record["cpu"], "server_pct") >= 0.0,
        "in-process server CPU is reported"
    );
}

#[test]
fn every_mode_writes_a_well_formed_record() {
    let records = bench(
        "closed",
        &[
            "--mode",
            "echo,unary,stream,batch,formation,memory",
            "--sessions",
            "4",
            "--streams",
            "2",
            "--batch-size",
            "2",
            "--duration",
            "0.3",
            "--warmup",
            "0.1",
        ],
    );
    let modes: Vec<&str> = records
        .iter()
        .map(|r| r["mode"].as_str().unwrap())
        .collect();
    assert_eq!(
        modes,
        [
            "echo-unary",
            "unary",
            "echo-stream",
            "stream",
            "echo-batch",
            "batch",
            "echo-formation",
            "formation",
            "memory"
        ]
    );
    for record in &records[..8] {
        check_load_record(record, 0.0);
    }
    for control in ["unary", "stream", "batch", "formation"] {
        let record = records.iter().find(|r| r["mode"] == control).unwrap();
        assert_eq!(record["baseline"], format!("echo-{control}"));
        let ratio = &record["ratio_to_echo"];
        assert!(
            number(ratio, "p50") > 0.0 && number(ratio, "throughput") > 0.0,
            "{ratio}"
        );
    }
    let batch = records.iter().find(|r| r["mode"] == "batch").unwrap();
    assert_eq!(
        number(batch, "steps"),
        2.0 * number(batch, "messages"),
        "two sessions per batch message"
    );
    let formation = records.iter().find(|r| r["mode"] == "formation").unwrap();
    assert_eq!(
        number(formation, "steps"),
        2.0 * number(formation, "messages"),
        "two sessions per formation message"
    );
    let memory = &records[8]["memory"];
    assert_eq!(number(memory, "sessions"), 4.0);
    assert!(number(memory, "rss_after_bytes") > 0.0 && number(memory, "rss_before_bytes") > 0.0);
}

#[test]
fn open_loop_runs_at_the_given_rate() {
    let records = bench(
        "open",
        &[
            "--mode",
            "echo,stream",
            "--sessions",
            "3",
            "--rate",
            "200",
            "--duration",
            "0.5",
            "--warmup",
            "0.1",
        ],
    );
    assert_eq!(records.len(), 2);
    for record in &records {
        check_load_record(record, 200.0);
        // 3 sessions at 200 Hz for 0.5 s offer 300 slots (one more per
        // session at the window's edges). However loaded the machine, the
        // pacer never steps past them; how many it reaches is the machine's
        // business, not the test's.
        let offered = 3.0 * 200.0 * 0.5 + 3.0;
        let taken = number(record, "steps") + number(record, "skipped_slots");
        assert!(taken <= offered, "more steps than slots: {record}");
    }
}

#[test]
fn a_bad_flag_is_named() {
    let output = Command::new(env!("CARGO_BIN_EXE_skyhold"))
        .args(["bench", "--mode", "stream,warp"])
        .output()
        .expect("skyhold runs");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("--mode") && stderr.contains("warp"),
        "{stderr}"
    );
}
