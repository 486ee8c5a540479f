//! Integration tests of the runtime, one binary of commented modules.
//!
//! Everything here uses real bundles, really dlopen'ed: the `eima_common`
//! bundle and the fixtures under `tests/fixtures/`, built by Cargo into
//! `target/<profile>/deps/` because they are (cdylib + rlib) dev-dependencies
//! of this package. The `eima` binary is the one Cargo built for these tests.

/// Helpers: the binary, bundle paths, temporary manifests.
mod support;

/// `eima plugins`: listing the seed manifests' bundles, and every way a bundle
/// can fail to load, checked by exit code and message.
mod plugins_cli;

/// Loading through the runtime library: several bundles in one process,
/// attribute checks, and panics inside plugins contained.
mod loading;

/// `eima validate`: the paper's Table II, one test per validation rule (exit
/// code, line and column), hostile input, and the JSON contract.
mod validate_cli;

/// `eima export --scxml`: round trip through an independent XML reader.
mod export_cli;

/// `eima translate`: the embodied machine, and every translation failure
/// located in the action and the manifest.
mod translate_cli;

/// `eima run`: actions run end to end on the test platform's simulation,
/// determinism, embodied machines, and fault containment.
mod run_cli;

/// `eima run --scenario`: the true world changes the outcome (mass,
/// friction, position), and every bad scenario is refused, located, exit 78.
mod scenario_cli;

/// The run report's `joints` and `arm`, from a driver's `arm.joints`,
/// `arm.flange_pose` and its declared joint limits.
mod joints_cli;

/// The three platforms (Melfa RV-3SB + PG70 + Weiss, PA-10 + Barrett + JR3,
/// Franka Panda + Franka Hand)
/// through `eima run`: the same seed actions on the bottle and the salt, the
/// behaviour envelope (what holds, what slips and is felt to slip), noise,
/// determinism, collisions, a dead device link, and the mappings.
mod platforms_cli;

/// The Panda's URDF (issue 18): a file attribute of the manifest, resolved
/// against the manifest's folder; a chain the arm cannot be built from
/// refused at the URDF's file:line, exit 78.
mod panda_cli;

/// The realtime clock's per-call time budgets in thread CPU time (a
/// controller, a condition and a driver of the misbehaving fixture burning
/// CPU: a fault, exit 70; a generous budget: none; lockstep: ignored), its
/// status line (on a terminal only) and `-v` logs.
mod realtime_cli;

/// The watchdogs: the drivers' own command watchdogs brake the arm when the
/// control thread stalls; the runtime's deadline on every plugin call ends
/// a run whose call never returns, on both clocks; the control socket works
/// while a call is stuck; no spurious trips beside a CPU hog.
mod watchdog_cli;

/// Third-party development: the template bundle, built outside the
/// workspace against its plugin-api, dropped into a manifest and really used.
mod third_party;

/// The compatibility policy: bundles built against the same, an older and a
/// newer plugin-api of the line.
mod compat;

/// `eima demo`: every platform, the paper's demonstrations, from any folder.
mod demo_cli;

/// `eima plot`: the paper's Fig. 7 from a recording, and its refusals.
mod plot_cli;

/// `eima sweep`: each row what `eima run` gives in its world, the same rows
/// from any workers, the map, and bad sweeps refused.
mod sweep_cli;

/// Recordings checked by other people's implementations: every message
/// against its channel's JSON Schema (`jsonschema`), zstd chunks, the same
/// bytes every lockstep run, no NaN recorded.
mod recording_cli;

/// Recordings in Foxglove's 3D panel: the arm's frames on `/tf`, the table,
/// the objects and the arm on `/scene/…`, checked against the run.
mod scene_cli;

/// `eima serve`: drivers started once across actions, the world persisting
/// until `reset`, events, bad and oversized requests refused while the
/// robot holds, SIGTERM mid-action, faults, `eima submit`/`eima status`.
mod serve_cli;

/// `eima serve` over Zenoh, with the official Python binding: two actions
/// submitted, their events and outcomes received; one client, two servers.
#[cfg(feature = "zenoh")]
mod serve_zenoh;
