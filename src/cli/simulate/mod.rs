//! `skyhold simulate`: flies a scenario on the built-in reference plant with
//! one or all controllers, prints a comparison table and writes
//! `DIR/trace.csv` (one table, a `controller` column), `DIR/summary.json`
//! and SVG plots (see `sim::plots`). With `--seeds N` every controller flies
//! N noise seeds (`--seed`, `--seed + 1`, ...); the table and the top-level
//! summary are the worst case over them, the trace and plots are of the first seed.
//! When the scenario has its sensor drift, every controller also flies the
//! same seeds without it (`clean` in the summary), and a second table puts
//! roll/pitch, yaw and sideslip of both side by side: control quality and
//! fault handling apart.

use std::fs;
use std::io::{BufWriter, IsTerminal};
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;

use skyhold_control::{ControllerConfig, ControllerKind, YawMode, preset};
use skyhold_sim::{self as sim, Airframe, AirframeFile, Scenario, Summary};

use super::CliResult;

mod plots;
mod table;

/// `--controller`: one kind by name, or `all` of them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Kinds(pub Vec<ControllerKind>);

fn controller_choice(text: &str) -> Result<Kinds, String> {
    if text == "all" {
        Ok(Kinds(ControllerKind::ALL.to_vec()))
    } else {
        text.parse()
            .map(|kind| Kinds(vec![kind]))
            .map_err(|e| format!("{e}, or all"))
    }
}

#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// Scenario to fly: `paper` (Section 6 of the paper), or a scenario TOML
    /// file of what differs from it (docs/scenario.md, "Scenario files").
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    /// Controller to fly (composite, backstepping, cascade, indi), or all of them
    /// on the same seeds.
    #[arg(long, default_value = "all", value_parser = controller_choice)]
    pub controller: Kinds,
    /// Preset of the composite controller (`default` or `paper`); the
    /// baselines always fly their `default`.
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// No rate gyro: the controller gets attitude only (the drift is then unobservable).
    #[arg(long)]
    pub no_gyro: bool,
    /// Constant rate-gyro bias, deg/s, on the body rates P,Q,R; none by default.
    #[arg(long, value_name = "P,Q,R", value_parser = three_deg)]
    pub gyro_bias: Option<[f64; 3]>,
    /// The composite does not fit the gyro's bias over its healthy period
    /// (`fault.estimate_gyro_bias` off; the presets fit it).
    #[arg(long)]
    pub no_gyro_bias_fit: bool,
    /// No attitude-sensor drift fault.
    #[arg(long)]
    pub no_fault: bool,
    /// No sensor range clipping.
    #[arg(long)]
    pub no_clip: bool,
    /// No 1-cos gust.
    #[arg(long)]
    pub no_gust: bool,
    /// No sinusoidal disturbance.
    #[arg(long)]
    pub no_harmonic: bool,
    /// No measurement noise.
    #[arg(long)]
    pub no_noise: bool,
    /// Noise seed (the first one with --seeds).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of seeds to fly; the report is the worst case over them.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    /// Airframe TOML file of the plant (default: the embedded Aerosonde,
    /// airframes/aerosonde.toml).
    #[arg(long)]
    pub airframe: Option<PathBuf>,
    /// Airframe TOML file the controllers are told (their model: surface
    /// limits, trim airspeed, nominal G, the gains derived for them).
    /// Default: the plant's own, so a mismatch is only ever on purpose.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Yaw mode of the scenario and of every controller: `track` holds the
    /// path and steps the yaw reference; `coordinated` turns the path with
    /// the bank and the yaw reference with the commanded bank.
    #[arg(long, default_value = "track", value_parser = yaw_mode)]
    pub yaw_mode: YawMode,
    /// Simulated time, s (default: the scenario's, 20 s for `paper`).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Controller rate, Hz (default 100; the plant runs at 1 kHz).
    #[arg(long)]
    pub control_rate: Option<f64>,
    /// Output directory.
    #[arg(long, default_value = "out/simulate")]
    pub out: PathBuf,
    /// Directory for the SVG plots (default: the output directory).
    #[arg(long)]
    pub plot_dir: Option<PathBuf>,
    /// Skip the SVG plots.
    #[arg(long)]
    pub no_plots: bool,
}

/// Three comma-separated degree values, in radians.
fn three_deg(text: &str) -> Result<[f64; 3], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|e| format!("{v:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match values[..] {
        [p, q, r] if values.iter().all(|v| v.is_finite()) => {
            Ok([p.to_radians(), q.to_radians(), r.to_radians()])
        }
        _ => Err(format!("expected three finite numbers P,Q,R, got {text:?}")),
    }
}

fn yaw_mode(text: &str) -> Result<YawMode, String> {
    text.parse()
}

/// The scenario the flags describe.
pub fn scenario_from(args: &SimulateArgs) -> skyhold_control::Result<Scenario> {
    let mut s = Scenario::named_or_file(&args.scenario)?;
    s.gyro &= !args.no_gyro;
    if let Some(b) = args.gyro_bias {
        s.gyro_bias = b.into();
    }
    s.fault.enabled &= !args.no_fault;
    s.clipping &= !args.no_clip;
    s.gust.enabled &= !args.no_gust;
    s.harmonic.enabled &= !args.no_harmonic;
    s.noise.enabled &= !args.no_noise;
    s.yaw_mode = args.yaw_mode;
    if let Some(d) = args.duration {
        s.duration = d;
    }
    if let Some(r) = args.control_rate {
        s.control_rate_hz = r;
    }
    let violations = s.validate();
    if violations.is_empty() {
        Ok(s)
    } else {
        Err(skyhold_control::Error::InvalidArgument(violations))
    }
}

/// The configuration flown for `kind`: its preset, told the controllers'
/// model of the vehicle, the scenario's control rate, yaw mode, sensor range
/// and sensor noise (`skyhold_sim::configure_for`).
pub fn config_for(
    kind: ControllerKind,
    composite_preset: &str,
    scenario: &Scenario,
    model: &Airframe,
) -> skyhold_control::Result<ControllerConfig> {
    let name = if kind == ControllerKind::Composite {
        composite_preset
    } else {
        "default"
    };
    let mut config = preset(kind, name)?;
    sim::configure_for(scenario, model, &mut config).map_err(|e| e.prefixed(kind.name()))?;
    Ok(config)
}

/// The kinds a run flies: every one asked for, except, when more than one
/// is asked for, those the scenario's sensors cannot serve (INDI without a
/// gyro), each skipped with the reason printed. Asked for alone, such a
/// kind is flown and refused by its own validation.
fn flown_kinds(asked: &[ControllerKind], scenario: &Scenario) -> Vec<ControllerKind> {
    if asked.len() == 1 {
        return asked.to_vec();
    }
    asked
        .iter()
        .copied()
        .filter(|kind| {
            let skip = kind.requires_gyro() && !scenario.gyro;
            if skip {
                println!("{kind}: skipped, it needs a rate gyro and this run has none (--no-gyro)");
            }
            !skip
        })
        .collect()
}

fn load(path: Option<&PathBuf>) -> skyhold_control::Result<Airframe> {
    match path {
        Some(path) => Airframe::from_file(path),
        None => Ok(Airframe::aerosonde()),
    }
}

pub fn run(args: SimulateArgs) -> CliResult {
    let scenario = scenario_from(&args)?;
    let airframe = load(args.airframe.as_ref())?;
    let model = match &args.model {
        Some(_) => load(args.model.as_ref())?,
        None => airframe.clone(),
    };
    let kinds = flown_kinds(&args.controller.0, &scenario);
    let configs = kinds
        .iter()
        .map(|&k| {
            let mut config = config_for(k, &args.preset, &scenario, &model)?;
            if let ControllerConfig::Composite(c) = &mut config {
                c.fault.estimate_gyro_bias &= !args.no_gyro_bias_fit;
            }
            Ok(config)
        })
        .collect::<skyhold_control::Result<Vec<_>>>()?;
    let seeds: Vec<u64> = (0..args.seeds).map(|i| args.seed.wrapping_add(i)).collect();
    // The same run without the drift, when it has one.
    let clean = scenario.fault.enabled.then(|| {
        let mut clean = scenario.clone();
        clean.fault.enabled = false;
        clean
    });
    // Every run is independent: all of them, over every controller, seed
    // and drift setting, are flown on all cores at once and gathered back
    // in order, so the output is the same as one run after another.
    let scenarios: Vec<&Scenario> = std::iter::once(&scenario).chain(&clean).collect();
    let (n_scenarios, n_seeds) = (scenarios.len(), seeds.len());
    let jobs: Vec<(usize, usize, usize)> = (0..configs.len())
        .flat_map(|c| (0..n_scenarios).flat_map(move |s| (0..n_seeds).map(move |i| (c, s, i))))
        .collect();

    let bar = if std::io::stdout().is_terminal() {
        ProgressBar::new(jobs.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs").expect("static template"),
    );
    // Only the first seed's trace (with the drift) is plotted; the others
    // are dropped as soon as their run ends, so memory stays that of one
    // trace per controller and core.
    let results = jobs
        .par_iter()
        .map(|&(c, s, i)| {
            let result = sim::run(scenarios[s], &configs[c], &airframe, seeds[i])?;
            bar.inc(1);
            Ok((result.summary, (s == 0 && i == 0).then_some(result.trace)))
        })
        .collect::<skyhold_control::Result<Vec<_>>>()?;
    let mut traces = Vec::new();
    let mut per_controller: Vec<(String, Vec<Summary>)> = Vec::new();
    let mut clean_worst: Vec<Option<Summary>> = Vec::new();
    let mut results = results.into_iter();
    for config in &configs {
        let mut summaries = Vec::new();
        for (summary, trace) in results.by_ref().take(n_seeds) {
            summaries.push(summary);
            traces.extend(trace);
        }
        per_controller.push((config.kind().name().to_string(), summaries));
        let clean_runs: Vec<Summary> = (results.by_ref())
            .take((n_scenarios - 1) * n_seeds)
            .map(|(summary, _)| summary)
            .collect();
        clean_worst.push(Summary::worst(&clean_runs));
    }
    bar.finish_and_clear();

    fs::create_dir_all(&args.out).map_err(|e| at(&args.out, e))?;
    let trace_refs: Vec<_> = traces.iter().collect();
    let csv = args.out.join("trace.csv");
    let file = fs::File::create(&csv).map_err(|e| at(&csv, e))?;
    sim::write_csv(&trace_refs, BufWriter::new(file)).map_err(|e| at(&csv, e))?;
    let worst: Vec<Summary> = per_controller
        .iter()
        .filter_map(|(_, runs)| Summary::worst(runs))
        .collect();
    let mut controllers = serde_json::Map::new();
    for (((label, runs), (w, config)), clean) in per_controller
        .iter()
        .zip(worst.iter().zip(&configs))
        .zip(&clean_worst)
    {
        let mut entry = serde_json::to_value(w)?;
        entry["per_seed"] = serde_json::to_value(runs)?;
        entry["config"] = serde_json::to_value(config)?;
        if let Some(clean) = clean {
            entry["clean"] = serde_json::to_value(clean)?;
        }
        controllers.insert(label.clone(), entry);
    }
    let summary = json!({
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "scenario": scenario,
        "airframe": airframe,
        "model": model,
        "composite_preset": args.preset,
        "seeds": seeds,
        "controllers": controllers,
    });
    let summary_path = args.out.join("summary.json");
    fs::write(
        &summary_path,
        serde_json::to_string_pretty(&summary)? + "\n",
    )
    .map_err(|e| at(&summary_path, e))?;
    let mut written = vec![args.out.join("trace.csv"), args.out.join("summary.json")];
    let mut notes = Vec::new();
    if !args.no_plots {
        let dir = args.plot_dir.as_ref().unwrap_or(&args.out);
        fs::create_dir_all(dir).map_err(|e| at(dir, e))?;
        let figures = plots::write_all(dir, &scenario, &trace_refs)?;
        written.extend(figures.written);
        notes.extend(figures.notes);
    }

    table::print_table(&scenario, &airframe, &model, &seeds, &worst);
    println!();
    table::print_fair_table(&worst, &clean_worst);
    println!();
    for path in written {
        println!("wrote {}", path.display());
    }
    for note in notes {
        println!("{note}");
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// A file error that names the file.
fn at(path: &Path, err: impl std::fmt::Display) -> String {
    format!("{}: {err}", path.display())
}
