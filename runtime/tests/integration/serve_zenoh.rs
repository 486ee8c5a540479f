//! (compiled with the `zenoh` feature only)

use std::{
    io::{BufRead, BufReader},
    path::Path,
    process::Stdio,
    time::{Duration, Instant},
};

use serde_json::Value;

use crate::{
    serve_cli::{Served, free_port},
    support::{python, repo},
};

/// A zenoh peer configuration listening on `endpoint` alone, multicast scouting off.
fn zenoh_config(dir: &Path, name: &str, endpoint: &str) -> String {
    let p = dir.join(name);
    let text = format!(
        "{{ mode: \"peer\", listen: {{ endpoints: [\"{endpoint}\"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"
    );
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn client() -> std::process::Command {
    let mut c = python();
    c.arg(repo().join("runtime/tests/clients/zenoh_client.py"));
    c
}

/// Waits for `zenoh_client: subscribed` on the child's stderr; hands the reader back.
fn subscribed(child: &mut std::process::Child) -> BufReader<std::process::ChildStderr> {
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let until = Instant::now() + Duration::from_secs(30);
    let mut line = String::new();
    loop {
        line.clear();
        assert!(err.read_line(&mut line).unwrap() > 0, "the client ended before subscribing");
        if line.contains("zenoh_client: subscribed") {
            return err;
        }
        assert!(Instant::now() < until, "not subscribed: {line}");
    }
}

fn submit_payload(action: &str) -> String {
    serde_json::json!({"path": repo().join(action).display().to_string()}).to_string()
}

/// The client test: the official Python binding (eclipse-zenoh
/// 1.10.2) submits two actions over Zenoh (queryables `eima/<robot>/submit`)
/// and receives their events and outcomes (`eima/<robot>/events`): the
/// pick-and-place succeeds, and the same again fails, the bottle where the
/// first left it.
#[test]
fn a_python_zenoh_client_submits_two_actions_and_receives_their_events_and_outcomes() {
    let dir = tempfile::tempdir().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let config = zenoh_config(dir.path(), "zenoh.json5", &endpoint);
    let s = repo().join("scenarios/bottle.toml").display().to_string();
    let args = ["--scenario", &s, "--clock", "lockstep", "--robot", "melfa", "--zenoh-config", &config];
    let server = Served::start(dir.path(), &repo().join("manifests/melfa_rv3sb_pg70.toml"), &args);
    let mut events = client()
        .args([&endpoint, "melfa", "--events", "120", "--until-outcomes", "2"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _err = subscribed(&mut events);
    let mut ids = Vec::new();
    for _ in 0..2 {
        let out = client()
            .args([&endpoint, "melfa", "submit", &submit_payload("actions/pick_and_place.xml")])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let reply: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(reply["ok"], true, "{reply}");
        ids.push(reply["id"].as_u64().unwrap());
    }
    let out = events.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let events: Vec<Value> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let outcome = |id: u64| events.iter().find(|e| e["event"] == "outcome" && e["id"] == id).unwrap().clone();
    assert_eq!(outcome(ids[0])["result"], "success");
    assert_eq!(outcome(ids[1])["result"], "failure");
    for id in &ids {
        let states: Vec<&str> = events
            .iter()
            .filter(|e| e["event"] == "state" && e["id"] == *id)
            .map(|e| e["state"].as_str().unwrap())
            .collect();
        let o = outcome(*id);
        let reported: Vec<&str> =
            o["report"]["states"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
        assert_eq!(states, reported, "action {id}");
    }
    // Over Zenoh the status is the socket's.
    let out = client().args([&endpoint, "melfa", "status"]).output().unwrap();
    let status: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(status["driver_starts"], 1, "{status}");
    assert_eq!(status["robot"], "melfa");
    let out = server.terminate(Duration::from_secs(10));
    assert_eq!(out.code, 0, "{}", out.stderr);
}

/// One client drives two servers, one per platform: the same action
/// submitted to the Melfa and the Panda from one Python process, both
/// outcomes back.
#[test]
fn one_zenoh_client_drives_two_servers() {
    let dir = tempfile::tempdir().unwrap();
    let s = repo().join("scenarios/bottle.toml").display().to_string();
    let mut servers = Vec::new();
    let mut endpoints = Vec::new();
    for (robot, manifest) in [("melfa", "manifests/melfa_rv3sb_pg70.toml"), ("panda", "manifests/franka_panda.toml")] {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let sub = dir.path().join(robot);
        std::fs::create_dir_all(&sub).unwrap();
        let config = zenoh_config(&sub, "zenoh.json5", &endpoint);
        let args = ["--scenario", &s, "--clock", "lockstep", "--robot", robot, "--zenoh-config", &config];
        servers.push(Served::start(&sub, &repo().join(manifest), &args));
        endpoints.push(endpoint);
    }
    let out = client()
        .args([&endpoints.join(","), "--robots", "melfa,panda", "submit", &submit_payload("actions/grasp_lift.xml")])
        .args(["--outcomes", "120"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let lines: Vec<Value> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    for robot in ["melfa", "panda"] {
        let reply = lines.iter().find(|l| l["robot"] == robot && l.get("reply").is_some()).unwrap();
        assert_eq!(reply["reply"]["ok"], true, "{reply}");
        let outcome = lines.iter().find(|l| l["robot"] == robot && l["event"]["event"] == "outcome").unwrap();
        assert_eq!(outcome["event"]["result"], "success", "{robot}: {outcome}");
        let platform = &outcome["event"]["report"]["platform"];
        assert_eq!(platform, if robot == "melfa" { "melfa_rv3sb_pg70" } else { "franka_panda" });
    }
}
