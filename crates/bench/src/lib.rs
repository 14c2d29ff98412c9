//! `skyhold bench`: a load generator over real gRPC on loopback.
//!
//! By default it starts the control server in-process (the same
//! `service::serve` as `skyhold serve`) and, for the `echo` modes, an echo
//! server answering the same messages with a canned response of the same
//! size: the transport floor, measured in the same invocation so that the
//! ratios compare like with like on a noisy machine. See docs/benchmarks.md.

pub mod client;
pub mod cpu;
pub mod echo;
pub mod load;
pub mod memory;
pub mod mode;
pub mod pacer;
pub mod report;
pub mod server;
pub mod sessions;
pub mod workload;

use std::net::SocketAddr;
use std::time::Duration;

use tonic::transport::Channel;

use self::client::{Service, connect};
use self::cpu::{CLIENT_THREAD, CpuSnapshot, CpuUsage};
use self::echo::Templates;
use self::load::{LoadSpec, drive};
use self::mode::{Form, Mode};
use self::report::{CpuPerStep, Latency, Record, attach_ratios};
use self::server::InProcess;
use self::workload::{CLOSED_LOOP_DT, SessionFeed};
use skyhold_control::ControllerKind;
use skyhold_proto::{ResponseView, StepBatchRequest, StepRequest, StepResponse, step_batch_result};

pub type BenchError = Box<dyn std::error::Error + Send + Sync>;

/// Everything one invocation runs.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub modes: Vec<Mode>,
    /// Sessions per run; `None` means 1 (unary, stream), `batch_size` (batch)
    /// or 100,000 (memory).
    pub sessions: Option<usize>,
    /// Streams of the stream form; `None` means one per session.
    pub streams: Option<usize>,
    pub connections: usize,
    pub rate_hz: f64,
    pub duration: Duration,
    pub warmup: Duration,
    pub controller: ControllerKind,
    pub preset: String,
    pub batch_size: usize,
    /// The response view of the batch runs (control and echo alike, so that
    /// their ratio compares the same bytes); the other runs answer in full.
    pub view: ResponseView,
    /// An external control server; `None` starts one in-process.
    pub address: Option<SocketAddr>,
    /// The in-process control server's `--state-dir`; `None` keeps its
    /// sessions in memory. With one, the memory mode leaves its sessions
    /// there (so that a restart's restore of them can be timed).
    pub state_dir: Option<std::path::PathBuf>,
    /// Or in this Redis (as `skyhold serve --state-url`).
    pub state_url: Option<String>,
    pub server_threads: usize,
    pub client_threads: usize,
}

impl BenchConfig {
    fn sessions_for(&self, mode: Mode) -> usize {
        match (mode, self.sessions) {
            (_, Some(n)) => n.max(1),
            (Mode::Memory, None) => 100_000,
            (
                Mode::Control(Form::Batch | Form::Formation)
                | Mode::Echo(Form::Batch | Form::Formation),
                None,
            ) => self.batch_size.max(1),
            (_, None) => 1,
        }
    }

    fn dt(&self) -> f64 {
        if self.rate_hz > 0.0 {
            1.0 / self.rate_hz
        } else {
            CLOSED_LOOP_DT
        }
    }
}

/// The name of a response view in flags, records and tables.
pub fn view_name(view: ResponseView) -> &'static str {
    match view {
        ResponseView::Commands => "commands",
        ResponseView::Full | ResponseView::Unspecified => "full",
    }
}

/// The view `view_name` names.
pub fn parse_view(name: &str) -> Result<ResponseView, String> {
    [ResponseView::Full, ResponseView::Commands]
        .into_iter()
        .find(|v| view_name(*v) == name)
        .ok_or_else(|| format!("unknown view {name:?} (expected full or commands)"))
}

/// Runs every mode of `config`, one after another, and returns their records
/// with the ratios to their echo twins filled in.
pub fn run(config: &BenchConfig) -> Result<Vec<Record>, BenchError> {
    // The echo server always runs in-process; the control server unless
    // `--address` names one.
    let mut servers = InProcess::new(config.server_threads)?;
    let control_addr = match config.address {
        Some(addr) => addr,
        None => {
            let needed = config
                .modes
                .iter()
                .map(|m| config.sessions_for(*m))
                .max()
                .unwrap_or(1);
            servers.start_control(
                needed + 1,
                config.state_dir.clone(),
                config.state_url.clone(),
            )?
        }
    };
    let client = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(config.client_threads.max(1))
        .thread_name_fn(|| {
            use std::sync::atomic::{AtomicUsize, Ordering};
            static NEXT: AtomicUsize = AtomicUsize::new(0);
            format!("{CLIENT_THREAD}-{}", NEXT.fetch_add(1, Ordering::Relaxed))
        })
        .enable_all()
        .build()?;

    let records = client.block_on(async {
        let control = connect(control_addr, config.connections).await?;
        let mut echo: Option<Vec<Channel>> = None;
        let mut records = Vec::with_capacity(config.modes.len());
        for (run, &mode) in config.modes.iter().enumerate() {
            let record = match mode {
                Mode::Memory => {
                    if config.address.is_some() {
                        return Err(
                            "--mode memory reads this process's RSS, so it needs the in-process \
                                    server (leave out --address)"
                                .into(),
                        );
                    }
                    let count = config.sessions_for(mode);
                    let memory = memory::measure(
                        &control[0],
                        count,
                        config.controller,
                        &config.preset,
                        config.batch_size,
                        config.state_dir.is_some() || config.state_url.is_some(),
                    )
                    .await?;
                    memory_record(config, memory)
                }
                Mode::Control(form) => {
                    load_run(
                        config,
                        mode,
                        form,
                        Service::Control,
                        &control,
                        &control,
                        run,
                    )
                    .await?
                }
                Mode::Echo(form) => {
                    if echo.is_none() {
                        let templates = probe_responses(&control[0], config).await?;
                        let addr = servers.start_echo(templates)?;
                        echo = Some(connect(addr, config.connections).await?);
                    }
                    let channels = echo.as_ref().expect("echo server started");
                    load_run(config, mode, form, Service::Echo, channels, &control, run).await?
                }
            };
            eprintln!("skyhold bench: {} done", mode);
            records.push(record);
        }
        Ok::<_, BenchError>(records)
    })?;
    drop(client);
    drop(servers);
    let mut records = records;
    attach_ratios(&mut records, &config.modes);
    Ok(records)
}

/// Real responses of the control server in each view, the templates of the
/// echo answers so that both services put the same bytes on the wire. The
/// commands template is the same step, retried in a batch that asks for the
/// commands view.
async fn probe_responses(control: &Channel, config: &BenchConfig) -> Result<Templates, BenchError> {
    let id = format!("bench-probe-{}", std::process::id());
    sessions::create(
        control,
        std::slice::from_ref(&id),
        config.controller,
        &config.preset,
    )
    .await?;
    let mut target = client::Target::new(Service::Control, control.clone());
    let mut feed = SessionFeed::new(id.clone(), config.dt(), 0);
    let mut last = StepRequest::default();
    let mut response = StepResponse::default();
    // A few steps in, every estimate has moved off zero.
    for _ in 0..10 {
        last = feed.next_step();
        response = target.step(last.clone()).await?;
    }
    let last_probe = last.clone();
    let commands = target
        .batch(StepBatchRequest {
            steps: vec![last],
            view: ResponseView::Commands as i32,
        })
        .await
        .map(|r| r.results.into_iter().next());
    sessions::delete(control, std::slice::from_ref(&id)).await;
    let commands = match commands?.and_then(|r| r.result) {
        Some(step_batch_result::Result::Step(step)) => step,
        Some(step_batch_result::Result::Error(e)) => {
            return Err(format!("probe step: error {}: {}", e.code, e.message).into());
        }
        None => return Err("probe step: empty batch answer".into()),
    };
    let durable = response.durable_sequence.is_some();
    Ok(Templates {
        formation: echo::formation_record(&last_probe, durable),
        full: response,
        commands,
    })
}

async fn load_run(
    config: &BenchConfig,
    mode: Mode,
    form: Form,
    service: Service,
    channels: &[Channel],
    control: &[Channel],
    run: usize,
) -> Result<Record, BenchError> {
    let count = config.sessions_for(mode);
    let ids: Vec<String> = (0..count)
        .map(|i| format!("bench-{run}-{}-{i}", form.name()))
        .collect();
    if service == Service::Control {
        sessions::create(&control[0], &ids, config.controller, &config.preset).await?;
    }
    let streams = match form {
        Form::Stream => config.streams.unwrap_or(count).clamp(1, count),
        Form::Unary => count,
        Form::Batch | Form::Formation => count.div_ceil(config.batch_size.max(1)),
    };
    let spec = LoadSpec {
        form,
        service,
        sessions: ids.clone(),
        streams,
        batch_size: config.batch_size,
        // A formation answers the commands' columns alone.
        view: match form {
            Form::Batch => config.view,
            Form::Formation => ResponseView::Commands,
            Form::Unary | Form::Stream => ResponseView::Full,
        },
        rate_hz: config.rate_hz,
        dt: config.dt(),
        warmup: config.warmup,
        duration: config.duration,
    };
    // The echo server is always in-process; the control server only without --address.
    let in_process = service == Service::Echo || config.address.is_none();
    let (cpu_tx, cpu_rx) = tokio::sync::oneshot::channel::<CpuUsage>();
    let (window_tx, window_rx) = tokio::sync::oneshot::channel::<load::Window>();
    // The CPU is sampled at the edges of the measured window, not around setup.
    tokio::spawn(async move {
        let Ok(window) = window_rx.await else { return };
        tokio::time::sleep_until(window.start.into()).await;
        let before = CpuSnapshot::take();
        tokio::time::sleep_until(window.end.into()).await;
        let _ = cpu_tx.send(before.usage_until(&CpuSnapshot::take(), in_process));
    });
    let outcome = drive(&spec, channels, window_tx).await?;
    let cpu = cpu_rx.await.unwrap_or_default();
    if service == Service::Control {
        sessions::delete(&control[0], &ids).await;
    }
    let seconds = outcome.measured.as_secs_f64().max(1e-9);
    Ok(Record {
        mode: mode.name(),
        service: match service {
            Service::Control => "control",
            Service::Echo => "echo",
        }
        .to_string(),
        controller: config.controller.to_string(),
        sessions: count,
        streams,
        connections: channels.len(),
        batch_size: match form {
            Form::Batch | Form::Formation => config.batch_size,
            Form::Unary | Form::Stream => 1,
        },
        view: view_name(spec.view).to_string(),
        rate_hz: config.rate_hz,
        warmup_s: config.warmup.as_secs_f64(),
        duration_s: seconds,
        throughput_steps_per_s: outcome.steps as f64 / seconds,
        throughput_messages_per_s: outcome.messages as f64 / seconds,
        steps: outcome.steps,
        messages: outcome.messages,
        errors: outcome.errors,
        first_error: outcome.first_error,
        skipped_slots: outcome.skipped_slots,
        latency_us: Some(Latency::from_ns(&outcome.latency)),
        cpu_us_per_step: CpuPerStep::new(&cpu, outcome.steps as f64 / seconds),
        cpu,
        baseline: None,
        ratio_to_echo: None,
        memory: None,
    })
}

fn memory_record(config: &BenchConfig, memory: report::Memory) -> Record {
    Record {
        mode: Mode::Memory.name(),
        service: "control".to_string(),
        controller: config.controller.to_string(),
        sessions: memory.sessions,
        streams: 0,
        connections: 1,
        batch_size: config.batch_size,
        view: view_name(ResponseView::Full).to_string(),
        rate_hz: 0.0,
        warmup_s: 0.0,
        duration_s: memory.create_s,
        throughput_steps_per_s: 0.0,
        throughput_messages_per_s: 0.0,
        steps: memory.sessions as u64,
        messages: 0,
        errors: 0,
        first_error: None,
        skipped_slots: 0,
        latency_us: None,
        cpu_us_per_step: None,
        cpu: CpuUsage::default(),
        baseline: None,
        ratio_to_echo: None,
        memory: Some(memory),
    }
}
