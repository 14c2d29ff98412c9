//! The logs of the `skyhold` binary as a collector reads them: every line
//! JSON under `--log-format json` (the listening line on stdout too), each
//! RPC in a span with its method, session id and status code, and
//! `RUST_LOG` honoured when no log level is set.

use crate::common;

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::served::{BIN, Served};
use common::{create, step_request};
use serde_json::Value;
use skyhold_proto::ControllerKind;
use skyhold_proto::control_service_client::ControlServiceClient;
use tonic::Code;

/// Serves with `args` and `env`, creates a session, steps it, steps an
/// unknown one and stops the server; returns the stderr lines (stdout
/// must have said nothing after its listening line).
async fn a_short_session(args: &[&str], env: &[(&str, &str)]) -> Vec<String> {
    let mut command = Command::new(BIN);
    command
        .args(["serve", "--addr", "127.0.0.1:0"])
        .args(args)
        .env_remove("RUST_LOG")
        .env_remove("SKYHOLD_LOG_LEVEL")
        .envs(env.iter().copied())
        .stderr(Stdio::piped());
    let mut served = Served::spawn(command);
    let mut client = ControlServiceClient::connect(format!("http://{}", served.addr))
        .await
        .unwrap();
    create(&mut client, "logged", ControllerKind::Cascade).await;
    client.step(step_request("logged", 1)).await.unwrap();
    let missing = client.step(step_request("nobody", 1)).await.unwrap_err();
    assert_eq!(missing.code(), Code::NotFound);
    drop(client);
    served.terminate();
    tokio::task::spawn_blocking(move || {
        assert!(served.wait(Duration::from_secs(30)).success());
        let mut rest = String::new();
        served
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut rest)
            .unwrap();
        assert_eq!(rest, "", "one line on stdout");
        let mut stderr = String::new();
        served
            .child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut stderr)
            .unwrap();
        stderr.lines().map(str::to_owned).collect()
    })
    .await
    .unwrap()
}

fn json(lines: &[String]) -> Vec<Value> {
    lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

/// The `rpc finished` record of `method`.
fn finished<'a>(records: &'a [Value], method: &str) -> Option<&'a Value> {
    records.iter().find(|r| {
        r["fields"]["message"] == "rpc finished"
            && r["span"]["method"] == format!("/skyhold.v1.ControlService/{method}")
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_line_is_json_and_each_rpc_is_a_span_with_method_session_and_code() {
    let args = [
        "--log-format",
        "json",
        "--log-level",
        "debug",
        "--metrics-addr",
        "127.0.0.1:0",
    ];
    let mut command = Command::new(BIN);
    command
        .args(["serve", "--addr", "127.0.0.1:0"])
        .args(args)
        .stderr(Stdio::null());
    let served = Served::spawn(command);
    // The listening line on stdout is JSON, with both addresses as fields.
    assert!(
        served.listening.metrics_addr.is_some(),
        "{:?}",
        served.listening
    );
    drop(served);

    let stderr = a_short_session(&args, &[]).await;
    let records = json(&stderr);
    let serving = records
        .iter()
        .find(|r| r["fields"]["message"] == "serving")
        .expect("the serving line");
    // Every setting is a field of its own.
    for key in [
        "addr",
        "max_sessions",
        "session_ttl",
        "concurrency_limit",
        "metrics_addr",
    ] {
        assert!(serving["fields"][key].is_string(), "{key}: {serving}");
    }
    let create = finished(&records, "CreateSession").expect("CreateSession's line");
    assert_eq!(create["span"]["session_id"], "logged", "{create}");
    assert_eq!(create["span"]["code"], "OK", "{create}");
    assert_eq!(create["level"], "INFO", "{create}");
    assert!(create["fields"]["duration_ms"].is_number(), "{create}");
    let steps: Vec<&Value> = records
        .iter()
        .filter(|r| {
            r["fields"]["message"] == "rpc finished"
                && r["span"]["method"] == "/skyhold.v1.ControlService/Step"
        })
        .collect();
    assert_eq!(steps.len(), 2, "{steps:?}");
    assert_eq!(steps[0]["span"]["code"], "OK");
    assert_eq!(steps[0]["level"], "DEBUG", "steps log at debug");
    assert_eq!(steps[1]["span"]["session_id"], "nobody");
    assert_eq!(steps[1]["span"]["code"], "NOT_FOUND");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rust_log_is_honoured_when_no_log_level_is_set() {
    let json_logs = ["--log-format", "json"];
    let stderr = a_short_session(&json_logs, &[("RUST_LOG", "debug")]).await;
    let records = json(&stderr);
    assert!(
        finished(&records, "Step").is_some(),
        "RUST_LOG=debug shows steps"
    );

    // A log level given wins over RUST_LOG.
    let args = ["--log-format", "json", "--log-level", "warn"];
    let stderr = a_short_session(&args, &[("RUST_LOG", "debug")]).await;
    let records = json(&stderr);
    assert!(
        records
            .iter()
            .all(|r| r["level"] == "WARN" || r["level"] == "ERROR"),
        "{stderr:?}"
    );

    // Without either, info: session management but not steps.
    let stderr = a_short_session(&json_logs, &[]).await;
    let records = json(&stderr);
    assert!(finished(&records, "CreateSession").is_some(), "{stderr:?}");
    assert!(finished(&records, "Step").is_none(), "{stderr:?}");

    // A RUST_LOG that is no filter is an error that names it.
    let output = Command::new(BIN)
        .args(["serve", "--addr", "127.0.0.1:0"])
        .env("RUST_LOG", "skyhold=loud")
        .env_remove("SKYHOLD_LOG_LEVEL")
        .output()
        .unwrap();
    assert!(!output.status.success());
    let message = String::from_utf8_lossy(&output.stderr);
    assert!(message.contains("RUST_LOG"), "{message}");
}
