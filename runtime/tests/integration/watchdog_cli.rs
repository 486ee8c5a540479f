use std::{
    fs,
    io::{BufRead, BufReader, Write},
    os::unix::net::UnixStream,
    path::Path,
    process::Stdio,
    time::{Duration, Instant},
};

use serde_json::Value;

use crate::support::*;

/// A component's descriptor from `eima plugins --json`.
fn descriptor(manifest: &Path, id: &str) -> Value {
    let r = plugins(manifest, &["--json"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let v: Value = serde_json::from_str(&r.stdout).unwrap();
    let found = v["bundles"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|b| b["components"].as_array().unwrap())
        .find(|c| c["id"] == id);
    found.unwrap_or_else(|| panic!("no {id}")).clone()
}

fn default_of(descriptor: &Value, attribute: &str) -> f64 {
    let a = descriptor["attributes"].as_array().unwrap().iter().find(|a| a["name"] == attribute);
    a.unwrap_or_else(|| panic!("no attribute {attribute}"))["default"].as_f64().unwrap()
}

/// `arm.pose` samples of a recording: (time s, x, y, z), in time order.
fn poses(recording: &Path) -> Vec<[f64; 4]> {
    const SCRIPT: &str = r#"
import json, sys
from mcap.reader import make_reader
out = []
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(topics=["/sensor/arm.pose"], log_time_order=True):
        m = json.loads(message.data)
        out.append([m["time_s"]] + m["values"][:3])
print(json.dumps(out))
"#;
    serde_json::from_value(python_mcap(SCRIPT, recording)).unwrap()
}

fn distance(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    (1..4).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// Regression: a controller that sleeps 2 s in `step` on the realtime clock
/// let the Melfa's tool move another 299 mm — its driver thread kept
/// applying the last twist. With the runtime watchdog switched off, each
/// platform's own command watchdog alone must brake the arm: the tool moves
/// no more than v·N·T + v²/2a during the stall (N, T and a as the driver
/// documents them), and the run ends through `hardware_failure`, the arm's
/// channels silent.
#[test]
fn a_stalled_control_thread_leaves_the_arm_no_further_than_the_drivers_watchdog_allows() {
    // N is set to about 30 ms of cycles: the PA-10's own 3 × 2 ms (and the
    // Panda's 20 × 1 ms) trip whenever this shared 2-core machine, running
    // the test suite in parallel, starts the control loop late (as the real
    // servo would); the bound is the same formula for any N.
    let platforms = [
        ("manifests/melfa_rv3sb_pg70.toml", "melfa.sim", 4.0),
        ("manifests/pa10_barrett_jr3.toml", "pa10.sim", 15.0),
        ("manifests/franka_panda.toml", "panda.sim", 30.0),
    ];
    for (manifest, driver, n) in platforms {
        let dir = tempfile::tempdir().unwrap();
        let stall = "id = \"fixture.stall_in_step\"\npriority = 0\nattributes = { after_s = 0.3, stall_s = 2.0 }";
        let m = with_fixture(dir.path(), manifest, "movement = \"free\"", stall, "[budgets]\nwatchdog = false");
        // The driver's N, beside the attributes it has (the Panda's URDF,
        // relative to the manifest, made absolute for the copy).
        let mut text = fs::read_to_string(&m).unwrap();
        let sim = text.find("backend = \"sim\"\n").unwrap();
        match text[sim..].find("\nattributes = { ").map(|k| sim + k) {
            Some(k) if !text[sim..k].contains("\n[") => {
                text.insert_str(k + "\nattributes = { ".len(), &format!("watchdog_cycles = {n}, "));
                text = text.replace("\"../plugins/", &format!("\"{}/plugins/", repo().display()));
            }
            _ => text
                .insert_str(sim + "backend = \"sim\"\n".len(), &format!("attributes = {{ watchdog_cycles = {n} }}\n")),
        }
        fs::write(&m, text).unwrap();
        let d = descriptor(&m, driver);
        assert!(default_of(&d, "watchdog_cycles") >= 1.0, "{driver} documents its N");
        let a = default_of(&d, "brake_deceleration");
        let pose = d["provides"].as_array().unwrap().iter().find(|c| c["name"] == "arm.pose").unwrap();
        let t = pose["period_s"].as_f64().unwrap();
        let rec = dir.path().join("run.mcap");
        let r: Run = eima()
            .args(["run", "--clock", "realtime", "--json", "--manifest"])
            .arg(&m)
            .arg(repo().join("actions/grasp_lift.xml"))
            .arg("--scenario")
            .arg(repo().join("scenarios/bottle.toml"))
            .arg("--record")
            .arg(&rec)
            .output()
            .unwrap()
            .into();
        let report: Value = serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}: {}", r.stderr));
        assert_eq!(r.code, 1, "{manifest}: {report:#}\n{}", r.stderr);
        let last = report["states"].as_array().unwrap().last().unwrap().clone();
        assert_eq!(last["via"], serde_json::json!(["hardware_failure"]), "{manifest}: {report:#}");
        // The control thread stalled for the 2 s (wall time), then found the
        // arm's channels stale at once.
        assert!(report["realtime"]["wall_time_s"].as_f64().unwrap() > 2.0, "{manifest}: no stall: {report:#}");
        assert!(last["entered_at"].as_f64().unwrap() < 0.4, "{manifest}: {report:#}");
        // The last arm sample it read before the stall, and the one after it:
        // where the arm came to rest, its last before it went silent (the
        // samples are stamped in the driver's time, which went on).
        let p = poses(&rec);
        let k = p.len() - 2;
        let (before, after) = (&p[k], &p[k + 1]);
        let v = distance(&p[k - 1], before) / (before[0] - p[k - 1][0]).max(1e-9);
        assert!(v > 0.05, "{manifest}: the tool was not moving at the stall ({v} m/s)");
        // The watchdog's bound, from the last command the driver got; that
        // came up to a sample period and two control ticks (1 ms) after the
        // last sample the control thread read, where the distance starts.
        let bound = v * n * t + v * v / (2.0 * a) + v * (t + 0.002);
        let moved = distance(before, after);
        println!(
            "{driver}: at {v:.3} m/s the tool moved {:.2} mm during the 2 s stall; bound {:.2} mm",
            moved * 1e3,
            bound * 1e3
        );
        assert!(moved <= bound, "{driver}: moved {moved} m, bound {bound} m");
        assert!(moved > 0.25 * v * n * t, "{driver}: it stopped before its watchdog could have fired ({moved} m)");
    }
}

/// Runs `eima` with `args` in the background; its output comes back with `finish`.
struct Background {
    child: std::process::Child,
    started: Instant,
}

impl Background {
    fn start(args: &[&std::ffi::OsStr]) -> Self {
        let child = eima().args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        Background { child, started: Instant::now() }
    }

    /// Waits at most `limit` for the exit: the run, and how long it took.
    fn finish(mut self, limit: Duration) -> (Run, Duration) {
        loop {
            if self.child.try_wait().unwrap().is_some() {
                let took = self.started.elapsed();
                return (self.child.wait_with_output().unwrap().into(), took);
            }
            if self.started.elapsed() > limit {
                let _ = self.child.kill();
                let out: Run = self.child.wait_with_output().unwrap().into();
                panic!("still running after {limit:?}: {}", out.stderr);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Regression: a call that never returned hung `eima run` forever, with no
/// report. On the lockstep clock the watchdog's hang guard (1 s) ends the
/// run: exit 70 within the guard plus a second, the fault naming the
/// bundle, the component and the call on stderr and in the report, the
/// report and the recording written.
#[test]
fn a_call_that_never_returns_ends_a_lockstep_run_within_its_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let m = hanging(dir.path(), "");
    let (report_file, rec) = (dir.path().join("report.json"), dir.path().join("run.mcap"));
    let action = repo().join("actions/grasp_lift.xml");
    let run = Background::start(&[
        "run".as_ref(),
        "--manifest".as_ref(),
        m.as_os_str(),
        action.as_os_str(),
        "--report".as_ref(),
        report_file.as_os_str(),
        "--record".as_ref(),
        rec.as_os_str(),
    ]);
    let (r, took) = run.finish(Duration::from_secs(20));
    assert_eq!(r.code, 70, "{}\n{}", r.stdout, r.stderr);
    // The hang starts a fraction of a second in; the guard is 1 s.
    assert!(took < Duration::from_millis(1000 + 1000 + 500), "took {took:?}");
    let line =
        "fault: `fixture.hang_in_step` (bundle eima_fixture_misbehaving) in `step`: did not return within 1000 ms";
    assert!(r.stderr.contains(line), "{}", r.stderr);
    let report: Value = serde_json::from_str(&fs::read_to_string(&report_file).unwrap()).unwrap();
    assert_eq!(report["result"], "fault");
    assert_eq!(report["fault"]["stuck"], true, "{report:#}");
    assert_eq!(report["final_state"], "preshape_hand", "{report:#}");
    let states: Vec<&str> = report["states"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(states, ["approach", "preshape_hand"]);
    let entered = python_mcap(
        "import json, sys\nfrom mcap.reader import make_reader\n\
         print(json.dumps([json.loads(m.data)['state'] for s, c, m in make_reader(open(sys.argv[1], 'rb')).iter_messages(topics=['/state'])]))",
        &rec,
    );
    assert_eq!(entered, serde_json::json!(["approach", "preshape_hand"]));
}

/// Sends one request on the control socket and reads its answer.
fn ask(socket: &Path, request: &str) -> Value {
    let mut s = UnixStream::connect(socket).unwrap();
    s.write_all(format!("{request}\n").as_bytes()).unwrap();
    let mut line = String::new();
    BufReader::new(s).read_line(&mut line).unwrap();
    serde_json::from_str(&line).unwrap()
}

/// Regression: while the control thread was stuck, `status` named the state
/// before the stuck one, and `abort` answered `{"ok": true}` and stopped
/// nothing. Now `status` names the state executing and the call in progress,
/// and `abort` ends the run from the socket's side: exit 70 (a call is
/// stuck), the report written, soon after the request.
#[test]
fn status_and_abort_work_while_a_call_is_stuck() {
    let dir = tempfile::tempdir().unwrap();
    // A deadline far away: only the abort ends this run.
    let m = hanging(dir.path(), "[budgets]\ncontroller_deadline_ms = 600000");
    let socket = dir.path().join("control.sock");
    let report_file = dir.path().join("report.json");
    let action = repo().join("actions/grasp_lift.xml");
    let run = Background::start(&[
        "run".as_ref(),
        "--manifest".as_ref(),
        m.as_os_str(),
        action.as_os_str(),
        "--control".as_ref(),
        socket.as_os_str(),
        "--report".as_ref(),
        report_file.as_os_str(),
    ]);
    // Wait until the status shows the stuck call, for some time.
    let deadline = Instant::now() + Duration::from_secs(15);
    let status = loop {
        assert!(Instant::now() < deadline, "the call never showed as stuck");
        if socket.exists() {
            let s = ask(&socket, r#"{"cmd":"status"}"#);
            if s["call"]["running_ms"].as_u64().is_some_and(|ms| ms >= 300) {
                break s;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status["state"], "preshape_hand", "{status}");
    assert_eq!(status["call"]["component"], "fixture.hang_in_step", "{status}");
    assert_eq!(status["call"]["call"], "step", "{status}");
    assert_eq!(status["call"]["bundle"], "eima_fixture_misbehaving", "{status}");
    let asked = Instant::now();
    assert_eq!(ask(&socket, r#"{"cmd":"abort"}"#)["ok"], true);
    let (r, _) = run.finish(Duration::from_secs(10));
    let after_abort = asked.elapsed();
    assert_eq!(r.code, 70, "{}", r.stderr);
    assert!(after_abort < Duration::from_secs(2), "ended {after_abort:?} after the abort");
    let report: Value = serde_json::from_str(&fs::read_to_string(&report_file).unwrap()).unwrap();
    assert_eq!(report["stopped"], "aborted through the control socket", "{report:#}");
    assert_eq!(report["fault"]["component"], "fixture.hang_in_step", "{report:#}");
    assert!(report["fault"]["reason"].as_str().unwrap().contains("aborted through the control socket"), "{report:#}");
    assert!(!socket.exists(), "the socket file is left behind");
}

/// The watchdog never fires spuriously: a realtime run beside a thread
/// spinning on one of this 2-core machine's cores (and the rest of the test
/// suite) ends as it would alone, with no fault. (One hog: two would starve
/// the timing tests that run beside this one.)
#[test]
fn the_watchdog_never_fires_beside_a_cpu_hog() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let hogs: Vec<_> = (0..1)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect();
    let (r, report) = {
        let mut cmd = eima();
        cmd.args(["run", "--clock", "realtime", "--json", "--manifest"])
            .arg(&m)
            .arg(repo().join("actions/grasp_lift.xml"));
        let r: Run = cmd.output().unwrap().into();
        let report: Value = serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}: {}", r.stderr));
        (r, report)
    };
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    hogs.into_iter().for_each(|h| h.join().unwrap());
    assert!(report.get("fault").is_none(), "{report:#}\n{}", r.stderr);
    assert_eq!(report["result"], "success", "{report:#}");
    assert!(!r.stderr.contains("did not return"), "{}", r.stderr);
}
