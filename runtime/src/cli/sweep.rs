//! `eima sweep --manifest M [--manifest M2 …] ACTION.xml --scenario S.toml
//! --vary KEY=FROM..TO:POINTS … [--seeds N] [--jobs J] [--workers threads|processes] [--yes] -o DIR`:
//! the action run over every combination of the varied factors (and seeds)
//! on each platform, on the lockstep clock; one row per run in
//! `DIR/sweep.csv` and `DIR/sweep.json`, and the outcome's map over the
//! first two factors in `DIR/map.svg` (one panel per platform).
//!
//! Each run is the `eima run --json` of its world, deterministic per seed.
//! Workers are threads of this process by default (the bundles loaded and
//! the action translated once per platform; each run builds its own
//! components and drivers, in its own world), or `eima run` processes (a
//! plugin that aborts takes only its run with it).

use std::{
    io::{IsTerminal, Write},
    path::{Path, PathBuf},
    sync::{
        Mutex,
        atomic::{AtomicUsize, Ordering},
        mpsc,
    },
    time::Instant,
};

use eima_runtime::{
    Manifest, Registry, SearchPath,
    action::{ActionOptions, StateType},
    exec::{Outcome, RunOptions, StartError, prepare},
    exit,
    scenario::Scenario,
    sweep::{Factor, Grid, Key, Measures, Point},
    translate::EmbodiedMachine,
};

use super::{
    Failure,
    plugins::manifest_failure,
    print_text,
    run::scenario_failure,
    sweep_map::{self, Panel},
    translate::translate_action,
    validate::{ActionArgs, write_whole},
};

/// More runs than this need `--yes`.
const MAX_RUNS_UNASKED: usize = 100_000;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A platform manifest (TOML); give several to compare platforms side by side.
    #[arg(long, short, required = true)]
    manifest: Vec<PathBuf>,
    /// The abstract action (XML).
    action: PathBuf,
    /// The true world (TOML) whose object the factors vary.
    #[arg(long, value_name = "S.toml")]
    scenario: PathBuf,
    /// A factor: `KEY=FROM..TO:POINTS`, both ends included. Keys: `mass`
    /// (scales the object's true mass), `friction` (its static friction; the
    /// kinetic keeps the scenario's ratio), `position.x`, `position.y`
    /// (offsets from the scenario's pose, m).
    #[arg(long = "vary", required = true, value_name = "KEY=FROM..TO:POINTS")]
    vary: Vec<String>,
    /// Runs per combination, with seeds from the scenario's on.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Runs at once (default: every core).
    #[arg(long, short)]
    jobs: Option<usize>,
    /// Threads of this process, or `eima run` processes.
    #[arg(long, value_enum, default_value_t = Workers::Threads)]
    workers: Workers,
    /// Run even more than 100,000 runs.
    #[arg(long)]
    yes: bool,
    /// The folder to write sweep.csv, sweep.json and map.svg into (created if missing).
    #[arg(long, short)]
    out: PathBuf,
    /// Refuse action files larger than this many bytes.
    #[arg(long, default_value_t = ActionOptions::default().max_bytes, value_name = "BYTES")]
    max_bytes: u64,
}

/// Where the runs run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Workers {
    /// Threads of this process: bundles loaded once.
    Threads,
    /// `eima run` processes: a run that aborts takes only itself.
    Processes,
}

/// One platform, ready to run the grid.
struct Platform {
    manifest_path: PathBuf,
    action: PathBuf,
    max_bytes: u64,
    manifest: Manifest,
    registry: Registry,
    machine: EmbodiedMachine,
    scenario: Scenario,
    /// The first transport state: where the lift starts.
    lift: Option<String>,
}

/// One run's row.
struct Row {
    platform: usize,
    point: Point,
    measures: Measures,
}

pub fn run(args: &Args) -> Result<u8, Failure> {
    let factors = args
        .vary
        .iter()
        .map(|v| v.parse::<Factor>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Failure::new(exit::USAGE, e))?;
    let action = ActionArgs { action: args.action.clone(), max_bytes: args.max_bytes };
    let platforms =
        args.manifest.iter().map(|m| platform(m, &action, &args.scenario)).collect::<Result<Vec<_>, _>>()?;
    let seed = platforms[0].scenario.seed;
    let grid = Grid::new(factors, seed, args.seeds).map_err(|e| Failure::new(exit::USAGE, e))?;
    let total = grid.len().checked_mul(platforms.len()).ok_or_else(|| Failure::new(exit::USAGE, "too many runs"))?;
    if total > MAX_RUNS_UNASKED && !args.yes {
        return Err(Failure::new(
            exit::USAGE,
            format!("{total} runs is more than {MAX_RUNS_UNASKED}: add --yes to run them all, or give fewer points"),
        ));
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Failure::new(exit::IO_ERROR, format!("{}: cannot create: {e}", args.out.display())))?;
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let started = Instant::now();
    let (rows, error) = run_all(&platforms, &grid, (total, jobs, args.workers), &args.out)?;
    let wall = started.elapsed().as_secs_f64();
    write_outputs(&args.out, &platforms, &grid, &rows)?;
    if let Some(e) = error {
        return Err(Failure::many(exit::FAULT, [e, format!("{} of {total} runs done", rows.len())]));
    }
    print_text(&summary(&platforms, &rows, wall, jobs.min(total), args.workers, &args.out))?;
    Ok(if rows.iter().any(|r| r.measures.outcome == Outcome::Fault.name()) { exit::FAULT } else { exit::SUCCESS })
}

/// Loads `manifest`'s bundles, translates the action, reads the scenario,
/// and checks that one run can be prepared.
fn platform(manifest_path: &Path, action: &ActionArgs, scenario: &Path) -> Result<Platform, Failure> {
    let manifest = Manifest::from_path(manifest_path).map_err(manifest_failure)?;
    let registry = Registry::load(&manifest.bundles, &SearchPath::new(&manifest.dir))
        .map_err(|e| Failure::many(exit::CONFIG_ERROR, e.0))?;
    let machine = translate_action(action, &manifest, &registry)?;
    let scenario = Scenario::from_path(scenario, &machine.world).map_err(scenario_failure)?;
    if scenario.world.objects.is_empty() {
        return Err(Failure::new(
            exit::USAGE,
            format!("{}: the world has no object for the factors to vary", scenario.path.display()),
        ));
    }
    prepare(&machine, &manifest, &registry).map_err(|e| {
        let code = if matches!(e, StartError::Inconsistent(_)) { exit::DATA_ERROR } else { exit::CONFIG_ERROR };
        Failure::new(code, e)
    })?;
    let lift = machine.states.iter().find(|s| s.ty == StateType::Transport).map(|s| s.name.clone());
    Ok(Platform {
        manifest_path: manifest_path.to_path_buf(),
        action: action.action.clone(),
        max_bytes: action.max_bytes,
        manifest,
        registry,
        machine,
        scenario,
        lift,
    })
}

/// Every run of every platform on `jobs` workers, in grid order; the
/// progress on stderr when it is a terminal. After an error no further run
/// starts: the rows done so far, and the error.
fn run_all(
    platforms: &[Platform],
    grid: &Grid,
    (total, jobs, workers): (usize, usize, Workers),
    out: &Path,
) -> Result<(Vec<Row>, Option<String>), Failure> {
    let next = AtomicUsize::new(0);
    let (done, finished) = mpsc::channel::<(usize, Option<Row>, Option<String>)>();
    let temp = ScratchDir::new(out)?;
    let first_error = Mutex::new(None);
    let mut rows: Vec<Option<Row>> = (0..total).map(|_| None).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(total) {
            let (done, next, temp) = (done.clone(), &next, temp.path());
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= total {
                        break;
                    }
                    let (p, point) = (i / grid.len(), grid.point(i % grid.len()));
                    let run = match workers {
                        Workers::Threads => in_thread(&platforms[p], grid, &point),
                        Workers::Processes => {
                            in_process(&platforms[p], grid, &point, &temp.join(format!("{i}.toml"))).map(|m| (m, None))
                        }
                    };
                    // An error, or a run after which no other may start:
                    // no worker takes another run.
                    let (row, stop) = match run {
                        Ok((measures, stop)) => (Some(Row { platform: p, point, measures }), stop),
                        Err(e) => (None, Some(e)),
                    };
                    if stop.is_some() {
                        next.store(total, Ordering::Relaxed);
                    }
                    let last = stop.is_some();
                    if done.send((i, row, stop)).is_err() || last {
                        break;
                    }
                }
            });
        }
        drop(done);
        let mut progress = Progress::new(total);
        for (i, row, stop) in finished {
            rows[i] = row;
            if let Some(e) = stop {
                first_error.lock().expect("not poisoned").get_or_insert(e);
            }
            progress.advance();
        }
        progress.finish();
    });
    let error = first_error.into_inner().expect("not poisoned");
    Ok((rows.into_iter().flatten().collect(), error))
}

/// Where process workers' scenario files go while they run: a folder of
/// its own in the output folder, removed when the sweep ends.
struct ScratchDir(PathBuf);

impl ScratchDir {
    fn new(out: &Path) -> Result<Self, Failure> {
        let dir = out.join(format!(".sweep-{}", std::process::id()));
        std::fs::create_dir_all(&dir)
            .map_err(|e| Failure::new(exit::IO_ERROR, format!("{}: cannot create: {e}", dir.display())))?;
        Ok(Self(dir))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One run in this thread: its own components and drivers, its own world.
/// A run whose plugin call never returned leaves a thread stuck in the
/// plugin: its row is kept, with why no further run may start in this
/// process.
fn in_thread(p: &Platform, grid: &Grid, point: &Point) -> Result<(Measures, Option<String>), String> {
    let mut scenario = p.scenario.clone();
    scenario.world = grid.world(&p.scenario.world, point).map_err(|e| e.to_string())?;
    scenario.seed = point.seed;
    let mut prepared = prepare(&p.machine, &p.manifest, &p.registry).map_err(|e| e.to_string())?;
    prepared.use_scenario(&scenario);
    prepared.log_poses();
    let report = prepared.run(&RunOptions::default());
    let stop = report.fault.as_ref().filter(|_| report.stuck()).map(|f| {
        format!(
            "{}: it stays stuck in a plugin call, so no further run may start in this process; the rows of the runs done are written: sweep the rest with --workers processes",
            f.summary()
        )
    });
    Ok((Measures::of(&report, p.lift.as_deref()), stop))
}

/// One run as an `eima run` process, its world written as a scenario at `file`.
fn in_process(p: &Platform, grid: &Grid, point: &Point, file: &Path) -> Result<Measures, String> {
    let world = grid.world(&p.scenario.world, point).map_err(|e| e.to_string())?;
    let belief = p.machine.world.objects.first().map(|o| o.name.as_str());
    std::fs::write(file, eima_runtime::scenario::to_toml(&world, belief))
        .map_err(|e| format!("{}: {e}", file.display()))?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find eima itself: {e}"))?;
    let out = std::process::Command::new(exe)
        .arg("run")
        .arg("--manifest")
        .arg(&p.manifest_path)
        .arg(&p.action)
        .arg("--max-bytes")
        .arg(p.max_bytes.to_string())
        .arg("--scenario")
        .arg(file)
        .args(["--json", "--poses"])
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("cannot start `eima run`: {e}"))?;
    let _ = std::fs::remove_file(file);
    // A process that died (an aborting plugin, a signal) is that run's
    // fault, not the sweep's: its row says how it ended.
    let died = || Measures::died(&format!("`eima run` ended with {} and no report", out.status));
    let Ok(report) = serde_json::from_slice::<serde_json::Value>(&out.stdout) else { return Ok(died()) };
    Ok(Measures::of_json(&report, p.lift.as_deref()).unwrap_or_else(died))
}

/// The progress bar, on stderr when it is a terminal; nothing otherwise.
struct Progress {
    total: usize,
    done: usize,
    started: Instant,
    shown: Option<Instant>,
    terminal: bool,
}

impl Progress {
    fn new(total: usize) -> Self {
        Self { total, done: 0, started: Instant::now(), shown: None, terminal: std::io::stderr().is_terminal() }
    }

    fn advance(&mut self) {
        self.done += 1;
        if !self.terminal || self.shown.is_some_and(|t| t.elapsed().as_millis() < 100) && self.done < self.total {
            return;
        }
        self.shown = Some(Instant::now());
        let elapsed = self.started.elapsed().as_secs_f64();
        let rate = self.done as f64 / elapsed.max(1e-9);
        let left = (self.total - self.done) as f64 / rate.max(1e-9);
        let width = 30;
        let filled = width * self.done / self.total.max(1);
        let bar: String = (0..width).map(|k| if k < filled { '#' } else { '.' }).collect();
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\r[{bar}] {}/{} runs, {rate:.1} runs/s, {left:.0} s left ", self.done, self.total);
        let _ = err.flush();
    }

    fn finish(&self) {
        if self.terminal && self.shown.is_some() {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r\x1b[K");
            let _ = err.flush();
        }
    }
}

/// The factors' column names, then the measures'.
fn columns(grid: &Grid) -> Vec<&'static str> {
    let mut c = vec!["platform"];
    c.extend(grid.factors.iter().map(|f| f.key.name()));
    c.extend(["seed", "outcome", "final_state", "via", "detection_latency_s", "lag_mm", "sim_time_s", "fault"]);
    c
}

/// A CSV field, quoted when it must be.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_owned() }
}

/// sweep.csv, sweep.json and map.svg, each written whole.
fn write_outputs(out: &Path, platforms: &[Platform], grid: &Grid, rows: &[Row]) -> Result<(), Failure> {
    let opt = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v}"));
    let mut csv = columns(grid).join(",") + "\n";
    let mut json = Vec::with_capacity(rows.len());
    for r in rows {
        let m = &r.measures;
        let platform = &platforms[r.platform].manifest.platform;
        let mut fields = vec![csv_field(platform)];
        fields.extend(r.point.values.iter().map(|v| format!("{v}")));
        fields.extend([r.point.seed.to_string(), m.outcome.to_owned(), csv_field(&m.final_state)]);
        fields.extend([csv_field(&m.via.join("+")), opt(m.detection_latency_s), opt(m.lag_mm)]);
        fields.extend([format!("{}", m.sim_time_s), csv_field(m.fault.as_deref().unwrap_or(""))]);
        csv += &(fields.join(",") + "\n");
        let mut row = serde_json::Map::new();
        row.insert("platform".into(), platform.clone().into());
        for (f, v) in grid.factors.iter().zip(&r.point.values) {
            row.insert(f.key.name().into(), (*v).into());
        }
        row.insert("seed".into(), r.point.seed.into());
        if let serde_json::Value::Object(measures) =
            serde_json::to_value(m).map_err(|e| Failure::new(exit::IO_ERROR, e))?
        {
            row.extend(measures);
        }
        json.push(serde_json::Value::Object(row));
    }
    write_whole(&out.join("sweep.csv"), csv.as_bytes())?;
    let mut text = serde_json::to_string_pretty(&json).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
    text.push('\n');
    write_whole(&out.join("sweep.json"), text.as_bytes())?;
    let svg = sweep_map::svg(&panels(platforms, grid, rows), &axes(grid), &mass_lines(platforms, grid))
        .map_err(|e| Failure::new(exit::IO_ERROR, format!("cannot draw the map: {e}")))?;
    write_whole(&out.join("map.svg"), svg.as_bytes())
}

/// The map's axes: the first two factors, or the first and the seed.
fn axes(grid: &Grid) -> sweep_map::Axes {
    let x = &grid.factors[0];
    let seeds: Vec<f64> = (0..grid.seeds).map(|k| (grid.first_seed + k) as f64).collect();
    match grid.factors.get(1) {
        Some(y) => sweep_map::Axes { x: (x.key.label(), x.values()), y: (y.key.label(), y.values()) },
        None => sweep_map::Axes { x: (x.key.label(), x.values()), y: ("seed", seeds) },
    }
}

/// Each platform's share of successes in each cell of the map (NaN: no run).
fn panels(platforms: &[Platform], grid: &Grid, rows: &[Row]) -> Vec<Panel> {
    let (nx, ny) = (grid.factors[0].points, grid.factors.get(1).map_or(grid.seeds as usize, |f| f.points));
    platforms
        .iter()
        .enumerate()
        .map(|(p, platform)| {
            let mut counts = vec![(0usize, 0usize); nx * ny];
            for r in rows.iter().filter(|r| r.platform == p) {
                let i = r.point.indices[0];
                let j = r.point.indices.get(1).copied().unwrap_or((r.point.seed - grid.first_seed) as usize);
                let c = &mut counts[j * nx + i];
                c.0 += usize::from(r.measures.outcome == Outcome::Success.name());
                c.1 += 1;
            }
            let share = counts.iter().map(|(s, n)| if *n == 0 { f64::NAN } else { *s as f64 / *n as f64 }).collect();
            Panel { title: platform.manifest.platform.clone(), nx, ny, share }
        })
        .collect()
}

/// DESIGN.md's envelope on a mass axis: 1.5× and 3× the believed mass, in
/// the axis's units (× the scenario's true mass).
fn mass_lines(platforms: &[Platform], grid: &Grid) -> Vec<sweep_map::Line> {
    let p = &platforms[0];
    let (Some(belief), Some(truth)) = (p.machine.world.objects.first(), p.scenario.world.objects.first()) else {
        return Vec::new();
    };
    let on_x = grid.factors[0].key == Key::Mass;
    let on_y = grid.factors.get(1).is_some_and(|f| f.key == Key::Mass);
    if !on_x && !on_y {
        return Vec::new();
    }
    [(1.5, "1.5×"), (3.0, "3×")]
        .into_iter()
        .map(|(k, label)| sweep_map::Line { vertical: on_x, at: k * belief.mass / truth.mass, label })
        .collect()
}

/// What the sweep did, for stdout.
fn summary(platforms: &[Platform], rows: &[Row], wall: f64, jobs: usize, workers: Workers, out: &Path) -> String {
    let mut t = format!(
        "{} runs in {wall:.1} s on {jobs} {} ({:.1} runs/s); rows and map in {}\n",
        rows.len(),
        if workers == Workers::Threads { "threads" } else { "processes" },
        rows.len() as f64 / wall.max(1e-9),
        out.display()
    );
    for (p, platform) in platforms.iter().enumerate() {
        let count = |o: Outcome| rows.iter().filter(|r| r.platform == p && r.measures.outcome == o.name()).count();
        t += &format!(
            "  {}: {} success, {} failure, {} fault\n",
            platform.manifest.platform,
            count(Outcome::Success),
            count(Outcome::Failure),
            count(Outcome::Fault)
        );
    }
    t
}
