//! Parse + validate, and translation, of generated abstract machines of
//! 1,000 and 10,000 states, to show both scale linearly (target: 10k ≤ 12 ×
//! 1k). Translation runs against the test platform manifest
//! (`tests/fixtures/manifests/test_platform.toml`) with its bundles really
//! loaded.
//!
//! Run with `cargo bench -p eima-runtime --bench action_parse`; after
//! Criterion's report it prints the medians and their ratios.

use std::{fmt::Write as _, hint::black_box, path::PathBuf, time::Duration};

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput};
use eima_runtime::{
    Manifest, Registry, SearchPath,
    action::{ActionOptions, check_bytes, check_text},
    translate::translate,
};

/// A chain of `n` working states (move, grasp and transport in turn, the
/// moves and transports with a trajectory, each with two transitions), an object, a table, and the two
/// end states: every rule of the validator has work to do.
fn machine(n: usize) -> String {
    let mut s = String::from(
        "<statemachine name=\"generated\">\n  <object name=\"box\"><pose><position>0.4 0 0.05</position><orientation>0 0 0 1</orientation></pose><mass>0.5</mass><size>0.05 0.05 0.1</size></object>\n  <obstacle name=\"table\"><pose><position>0.4 0 -0.01</position></pose><size>0.8 1.2 0.02</size></obstacle>\n",
    );
    let ty = |i: usize| ["move", "grasp", "transport"][i % 3];
    for i in 0..n {
        // Grasp states hold the arm still (the mapping runs no trajectory follower there).
        let trajectory = if ty(i) == "grasp" {
            String::new()
        } else {
            format!(
                "\n    <trajectory frame=\"object\"><position>0 0 {:.3}</position><orientation>0 0 0 1</orientation></trajectory>",
                (i % 100) as f64 / 1000.0
            )
        };
        let _ = writeln!(
            s,
            "  <state name=\"s{i}\" type=\"{}\">\n    <movement>guarded</movement>\n    <hand_shape>pinch_grasp</hand_shape>{trajectory}\n  </state>",
            ty(i),
        );
    }
    s.push_str("  <state name=\"done\" type=\"success\"/>\n  <state name=\"failed\" type=\"failure\"/>\n");
    for i in 0..n {
        let next = if i + 1 == n { "done".to_owned() } else { format!("s{}", i + 1) };
        let _ = writeln!(s, "  <transition origin=\"s{i}\" destination=\"failed\"><grasp_lost/></transition>");
        let _ =
            writeln!(s, "  <transition origin=\"s{i}\" destination=\"{next}\"><success/><grasp_stable/></transition>");
    }
    s.push_str("</statemachine>\n");
    s
}

fn main() {
    let options = ActionOptions::default();
    let sizes = [1_000usize, 10_000];
    let inputs: Vec<String> = sizes.iter().map(|&n| machine(n)).collect();
    for (n, xml) in sizes.iter().zip(&inputs) {
        let checked = check_text("generated.xml", xml.as_bytes(), &options);
        assert!(checked.is_valid(), "the generated machine must be valid:\n{}", checked.render());
        assert_eq!(checked.machine.as_ref().unwrap().states.len(), n + 2);
    }

    let exe = std::env::current_exe().expect("exe");
    let out_dir: PathBuf = exe.ancestors().nth(3).expect("target dir").join("criterion");
    let mut c = Criterion::default()
        .output_directory(&out_dir)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8))
        .sample_size(20)
        .configure_from_args();
    let mut group = c.benchmark_group("parse_validate");
    for (n, xml) in sizes.iter().zip(&inputs) {
        group.throughput(Throughput::Elements(*n as u64));
        // As `eima validate` does: the file's bytes, read once, are parsed in
        // place (the copy that stands in for reading the file is not timed).
        group.bench_with_input(BenchmarkId::from_parameter(n), xml, |b, xml| {
            b.iter_batched(
                || xml.as_bytes().to_vec(),
                |bytes| black_box(check_bytes("generated.xml", bytes, &options).is_valid()),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();

    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo").to_path_buf();
    let manifest = Manifest::from_path(&repo.join("tests/fixtures/manifests/test_platform.toml")).expect("manifest");
    let deps = exe.parent().expect("deps");
    let search = SearchPath::with(None, &manifest.dir, Some(deps.join("action_parse")));
    let registry = Registry::load(&manifest.bundles, &search).expect("bundles");
    let checked: Vec<_> = inputs.iter().map(|xml| check_text("generated.xml", xml.as_bytes(), &options)).collect();
    for ch in &checked {
        let m = ch.machine.as_ref().expect("valid");
        if let Err(e) = translate(m, &ch.source, &manifest, &registry) {
            panic!("the generated machine must translate: {}", e[0]);
        }
    }
    let mut group = c.benchmark_group("translate");
    for (n, ch) in sizes.iter().zip(&checked) {
        group.throughput(Throughput::Elements(*n as u64));
        let m = ch.machine.as_ref().expect("valid");
        group.bench_with_input(BenchmarkId::from_parameter(n), m, |b, m| {
            b.iter(|| black_box(translate(m, &ch.source, &manifest, &registry).is_ok()))
        });
    }
    group.finish();
    c.final_summary();

    let median = |group: &str, n: usize| -> Option<f64> {
        let p = out_dir.join(group).join(n.to_string()).join("new/estimates.json");
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok()?;
        v["median"]["point_estimate"].as_f64()
    };
    println!("\naction_parse summary (medians of this run):");
    for group in ["parse_validate", "translate"] {
        if let (Some(a), Some(b)) = (median(group, 1_000), median(group, 10_000)) {
            println!(
                "  {group:15} 1,000 states {:9.3} ms   10,000 states {:9.3} ms   ratio {:5.2} (target ≤ 12)",
                a / 1e6,
                b / 1e6,
                b / a
            );
        }
    }
}
