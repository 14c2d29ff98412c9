//! `skyhold simulate` end to end: the files it writes, and `--airframe FILE`.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

use skyhold_sim::{AEROSONDE_TOML, Airframe, AirframeFile};

/// A fresh directory of this test's own, removed when dropped (a run
/// writes megabytes of traces and figures).
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<OsStr> for Scratch {
    fn as_ref(&self) -> &OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn scratch(name: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("skyhold-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    Scratch(dir)
}

fn simulate(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_skyhold"))
        .arg("simulate")
        .args(args)
        .output()
        .expect("the binary runs")
}

#[test]
fn writes_trace_summary_and_plots_for_every_controller() {
    let out = scratch("simulate-all");
    let o = simulate(&[
        "--scenario",
        "paper",
        "--controller",
        "all",
        "--duration",
        "6",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for name in ["composite", "backstepping", "cascade", "indi"] {
        assert!(stdout.contains(name), "table lacks {name}:\n{stdout}");
        assert!(out.join(format!("estimates_{name}.svg")).exists());
    }
    // The comparison apart: roll/pitch, yaw and sideslip, without the
    // scenario's drift beside with it, one row per controller.
    assert!(stdout.contains("no sensor drift"), "{stdout}");
    let fair: Vec<&str> = stdout
        .lines()
        .skip_while(|l| !l.starts_with("controller     roll/pitch"))
        .skip(1)
        .take_while(|l| !l.is_empty())
        .collect();
    assert_eq!(fair.len(), 4, "{stdout}");
    for row in &fair {
        let cells: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cells.len(), 8, "{row}");
        assert_eq!(cells[4], "|", "{row}");
    }
    // The auxiliary system carries the output filter's lag as well as the
    // saturation, so its figure is drawn even when no surface saturates.
    assert!(out.join("auxiliary_composite.svg").exists());
    for svg in ["attitude.svg", "surfaces.svg"] {
        let text = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(
            text.starts_with("<svg") && text.contains("<polyline"),
            "{svg} has no lines"
        );
    }
    let csv = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for column in [
        "controller",
        "t",
        "attitude_roll",
        "est_fault_yaw",
        "lumped_disturbance_pitch",
        "command_rudder",
        "zeta2_yaw",
        "g_hat_p_aileron",
    ] {
        assert!(header.contains(&column), "trace.csv lacks {column}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()));
    assert_eq!(rows.iter().filter(|r| r[0] == "cascade").count(), 600);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let composite = &summary["controllers"]["composite"];
    for field in [
        "max_abs_tracking_error_deg_after_5s",
        "rms_tracking_error_deg",
        "observer_error_deg_at_2s",
        "fault_estimate_error_deg_max_after_10s",
        "disturbance_settle_s",
        "saturated_fraction",
        "surfaces_within_limits",
        "fault_observable",
    ] {
        assert!(!composite[field].is_null(), "summary lacks {field}");
    }
    assert!(composite["max_abs_tracking_error_deg_after_5s"]["roll"].is_number());
    assert!(composite["rms_sideslip_deg_after_5s"].as_f64().unwrap() >= 0.0);
    // The clean twin is the same run without the drift: its fault estimate
    // has no drift to find, so the two summaries differ there.
    let clean = &composite["clean"];
    assert!(clean["rms_tracking_error_deg_after_5s"]["pitch"].is_number());
    assert_ne!(
        clean["rms_tracking_error_deg_after_5s"],
        composite["rms_tracking_error_deg_after_5s"]
    );
    assert!(header.contains(&"sideslip"));
    assert_eq!(summary["scenario"]["duration"], 6.0);
}

/// The Aerosonde with twice its roll inertia, named `name`, written into `dir`.
fn heavier_file(dir: &std::path::Path, name: &str) -> PathBuf {
    let heavier = AEROSONDE_TOML
        .replace("name = \"aerosonde\"", &format!("name = \"{name}\""))
        .replace("jx = 0.8244", "jx = 1.6");
    let path = dir.join("heavy.toml");
    std::fs::write(&path, &heavier).unwrap();
    path
}

/// The `summary.json` a successful run wrote into `out`.
fn summary_of(o: &std::process::Output, out: &std::path::Path) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn airframe_flag_loads_another_file() {
    let dir = scratch("airframe");
    let path = heavier_file(&dir, "heavy-test");
    let loaded = Airframe::from_file(&path).unwrap();
    assert_eq!(loaded.name, "heavy-test");
    assert_eq!(loaded.inertia.jx, 1.6);
    assert!(
        (loaded.effectiveness_at(25.0)[(0, 0)]
            - Airframe::aerosonde().effectiveness_at(25.0)[(0, 0)])
            .abs()
            > 10.0
    );

    let out = dir.join("out");
    let o = simulate(&[
        "--controller",
        "composite",
        "--duration",
        "2",
        "--no-plots",
        "--airframe",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let summary = summary_of(&o, &out);
    assert_eq!(summary["airframe"]["name"], "heavy-test");
    assert_eq!(summary["airframe"]["inertia"]["jx"], 1.6);
    assert!(String::from_utf8_lossy(&o.stdout).contains("heavy-test"));
    // The controllers were told the plant itself: their nominal G is its G.
    let nominal = &summary["controllers"]["composite"]["config"]["effectiveness"]["nominal"];
    let g = loaded.nominal_effectiveness().matrix();
    assert!((nominal["p"]["aileron"].as_f64().unwrap() - g[(0, 0)]).abs() < 1e-9);
    assert_eq!(summary["model"]["name"], "heavy-test");
}

#[test]
fn model_flag_tells_the_controllers_another_airframe() {
    let dir = scratch("model");
    let path = heavier_file(&dir, "heavy-model");
    let out = dir.join("out");
    let o = simulate(&[
        "--controller",
        "all",
        "--duration",
        "2",
        "--no-plots",
        "--model",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let summary = summary_of(&o, &out);
    // The plant is the embedded Aerosonde, every controller's model the file.
    assert_eq!(summary["airframe"]["name"], "aerosonde");
    assert_eq!(summary["model"]["name"], "heavy-model");
    let told = Airframe::from_file(&path)
        .unwrap()
        .nominal_effectiveness()
        .matrix();
    let c = &summary["controllers"];
    let composite = c["composite"]["config"]["effectiveness"]["nominal"]["p"]["aileron"]
        .as_f64()
        .unwrap();
    let backstepping = c["backstepping"]["config"]["effectiveness"]["p"]["aileron"]
        .as_f64()
        .unwrap();
    for v in [composite, backstepping] {
        assert!((v - told[(0, 0)]).abs() < 1e-9, "{v} vs {}", told[(0, 0)]);
    }
}

#[test]
fn a_bad_airframe_file_names_the_field() {
    let dir = scratch("bad-airframe");
    let path = dir.join("bad.toml");
    std::fs::write(&path, AEROSONDE_TOML.replace("jy = 1.135", "jy = -1.0")).unwrap();
    let o = simulate(&[
        "--airframe",
        path.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("inertia.jy"), "{stderr}");

    std::fs::write(
        &path,
        AEROSONDE_TOML.replace("C_m_alpha = -2.74", "C_m_alpha = \"steep\""),
    )
    .unwrap();
    let err = Airframe::from_file(&path).unwrap_err().to_string();
    assert!(err.contains("moments.C_m_alpha"), "{err}");
    let err = Airframe::from_file(dir.join("missing.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("airframe") && err.contains("missing.toml"),
        "{err}"
    );
}

#[test]
fn a_scenario_file_flies_what_it_changes_and_the_flags_still_apply() {
    let dir = scratch("scenario-file");
    let path = dir.join("roll_step.toml");
    std::fs::write(
        &path,
        "[fault]\namplitude = [0.0873, 0.0, 0.0]\nstart = 1.5\nwidth = 0.02\n[gust]\nenabled = false\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = simulate(&[
        "--scenario",
        path.to_str().unwrap(),
        "--controller",
        "composite",
        "--duration",
        "3",
        "--no-harmonic",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    let summary = summary_of(&o, &out);
    let s = &summary["scenario"];
    assert_eq!(s["name"], "roll_step", "named for the file");
    assert_eq!(s["fault"]["start"], 1.5);
    assert_eq!(s["fault"]["amplitude"][0], 0.0873);
    assert_eq!(s["gust"]["enabled"], false);
    assert_eq!(
        s["harmonic"]["enabled"], false,
        "the flags apply over the file"
    );
    assert_eq!(s["duration"], 3.0);
    assert_eq!(s["noise"]["gyro"], 0.002, "the rest is the paper's");

    std::fs::write(&path, "[fault]\nstrat = 1.5\n").unwrap();
    let o = simulate(&[
        "--scenario",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("fault.strat") && stderr.contains("roll_step.toml"),
        "{stderr}"
    );
}

#[test]
fn the_auxiliary_figure_shows_only_the_states_that_moved() {
    // The paper preset saturates the elevator briefly after 10 s.
    let out = scratch("simulate-paper-aux");
    let o = simulate(&[
        "--controller",
        "composite",
        "--preset",
        "paper",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = std::fs::read_to_string(out.join("auxiliary_composite.svg")).unwrap();
    assert!(
        svg.contains("elevator u - sat(u)"),
        "the saturated channel is shown"
    );
    assert!(
        !svg.contains("aileron u - sat(u)"),
        "a channel that stayed 0 is left out"
    );
}

#[test]
fn a_file_error_names_the_file() {
    let dir = scratch("simulate-file-error");
    let file = dir.join("not-a-directory");
    std::fs::write(&file, "").unwrap();
    let o = simulate(&["--controller", "cascade", "--out", file.to_str().unwrap()]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains(file.to_str().unwrap()), "{stderr}");
}

/// The runs fly on all cores; gathered in order, their files are the same
/// as those of one run after another on a single thread, but for the step
/// times measured on the way.
#[test]
fn the_output_does_not_depend_on_the_number_of_threads() {
    fn without_timing(value: &mut serde_json::Value) {
        match value {
            serde_json::Value::Object(map) => {
                map.remove("mean_step_time_us");
                map.values_mut().for_each(without_timing);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(without_timing),
            _ => {}
        }
    }
    let dir = scratch("threads");
    let files = |threads: &str| {
        let out = dir.join(threads);
        let o = Command::new(env!("CARGO_BIN_EXE_skyhold"))
            .env("RAYON_NUM_THREADS", threads)
            .args([
                "simulate",
                "--controller",
                "all",
                "--seeds",
                "3",
                "--duration",
                "2",
            ])
            .args(["--no-plots", "--out", out.to_str().unwrap()])
            .output()
            .expect("the binary runs");
        let mut summary = summary_of(&o, &out);
        without_timing(&mut summary);
        // The command line, which names this run's own `--out`.
        summary.as_object_mut().unwrap().remove("command");
        let csv = std::fs::read_to_string(out.join("trace.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let timed = header.iter().position(|&c| c == "step_time_ns").unwrap();
        let trace: Vec<Vec<String>> = csv
            .lines()
            .map(|line| {
                let mut cells: Vec<String> = line.split(',').map(str::to_owned).collect();
                cells.remove(timed);
                cells
            })
            .collect();
        let stdout = String::from_utf8_lossy(&o.stdout);
        let table: Vec<String> = stdout
            .lines()
            .filter(|l| !l.starts_with("wrote"))
            .map(str::to_owned)
            .collect();
        (summary, trace, table)
    };
    let (one, all) = (files("1"), files("4"));
    assert_eq!(one.0["seeds"].as_array().unwrap().len(), 3);
    assert!(one.0["controllers"]["composite"]["clean"].is_object());
    assert!(one.0 == all.0, "summary.json differs");
    assert!(one.1.len() > 100);
    assert!(one.1 == all.1, "trace.csv differs");
    assert_eq!(one.2, all.2, "the tables differ");
}
