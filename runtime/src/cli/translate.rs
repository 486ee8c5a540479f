//! `eima translate --manifest M.toml ACTION.xml [--json]`: the embodied
//! machine of an action on one platform.

use std::{fmt::Write as _, path::PathBuf};

use eima_runtime::{
    Manifest, Registry, SearchPath,
    diagnostic::Style,
    exit,
    translate::{Blame, EmbodiedMachine, translate},
};

use super::{
    Failure,
    plugins::manifest_failure,
    print_json, print_text,
    validate::{ActionArgs, read_action},
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The platform manifest (TOML).
    #[arg(long, short)]
    manifest: PathBuf,
    #[command(flatten)]
    action: ActionArgs,
    /// Print the embodied machine as JSON (the format `eima run --embodied` reads).
    #[arg(long)]
    json: bool,
}

/// Validates the action, loads the manifest and its bundles, translates.
pub fn embodied(manifest: &std::path::Path, action: &ActionArgs) -> Result<EmbodiedMachine, Failure> {
    let manifest = Manifest::from_path(manifest).map_err(manifest_failure)?;
    let registry = Registry::load(&manifest.bundles, &SearchPath::new(&manifest.dir))
        .map_err(|e| Failure::many(exit::CONFIG_ERROR, e.0))?;
    translate_action(action, &manifest, &registry)
}

/// Reads and validates an action (its diagnostics on stderr) and translates
/// it: exit 65 for the action's problems, 78 for the manifest's or bundles'.
pub fn translate_action(
    action: &ActionArgs,
    manifest: &Manifest,
    registry: &Registry,
) -> Result<EmbodiedMachine, Failure> {
    let checked = read_action(action)?;
    eprint!("{}", checked.render_styled(Style::for_stderr()));
    let Some(machine) = &checked.machine else {
        return Err(Failure::new(exit::DATA_ERROR, format!("{} is not a valid action", action.action.display())));
    };
    translate(machine, &checked.source, manifest, registry).map_err(|errors| {
        let code =
            if errors.iter().any(|e| e.blame == Blame::Configuration) { exit::CONFIG_ERROR } else { exit::DATA_ERROR };
        Failure::many(code, errors)
    })
}

pub fn run(args: &Args) -> Result<u8, Failure> {
    let machine = embodied(&args.manifest, &args.action)?;
    if args.json {
        let value = serde_json::to_value(&machine).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
        print_json(&value)?;
    } else {
        print_text(&text(&machine))?;
    }
    Ok(exit::SUCCESS)
}

fn value(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Array(xs) => {
            let items: Vec<String> = xs.iter().map(value).collect();
            format!("[{}]", items.join(", "))
        }
        other => other.to_string(),
    }
}

fn text(m: &EmbodiedMachine) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "embodied machine{} for platform {} — initial state {}, {} Hz",
        m.action.as_deref().map(|a| format!(" `{a}`")).unwrap_or_default(),
        m.platform,
        m.initial,
        m.control_rate_hz
    );
    for st in &m.states {
        let _ = writeln!(s, "\nstate {} ({}){}", st.name, st.ty.name(), if st.implicit { " [implicit]" } else { "" });
        for c in &st.controllers {
            let _ = writeln!(s, "  controller {} → {}, priority {}", c.id, c.actuator, c.priority);
            for a in c.attributes.entries.iter() {
                let _ = writeln!(s, "    {} = {}", a.name, value(&serde_json::json!(a.value)));
            }
        }
        for t in &st.transitions {
            let props: Vec<&str> = {
                let mut p: Vec<&str> = t.conditions.iter().map(|c| c.property.name()).collect();
                p.dedup();
                p
            };
            let _ = writeln!(
                s,
                "  → {} when {}{}",
                t.destination,
                props.join(" and "),
                if t.implicit { " [implicit]" } else { "" }
            );
            for c in &t.conditions {
                let attrs: Vec<String> = c
                    .attributes
                    .entries
                    .iter()
                    .map(|a| format!("{} = {}", a.name, value(&serde_json::json!(a.value))))
                    .collect();
                let _ = writeln!(
                    s,
                    "    condition {} ({}){}",
                    c.id,
                    c.property.name(),
                    if attrs.is_empty() { String::new() } else { format!(": {}", attrs.join(", ")) }
                );
            }
        }
    }
    s
}
