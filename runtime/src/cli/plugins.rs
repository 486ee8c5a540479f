//! `eima plugins --manifest M.toml [--json]`: load the bundles a manifest
//! names and list every component with its kind, actuator, channels and
//! attribute schema, and where each bundle was found.

use std::path::PathBuf;

use eima_plugin_api::{API_VERSION, AttrSpec, ComponentDescriptor, abi_stable::std_types::ROption};
use eima_runtime::{LoadedBundle, Manifest, ManifestError, Registry, SearchPath, diagnostic::Style, exit};
use serde_json::{Value, json};

use super::{Failure, print_json, print_text};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The platform manifest (TOML).
    #[arg(long, short)]
    manifest: PathBuf,
    /// Print one JSON object on stdout instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &Args) -> Result<u8, Failure> {
    let manifest = Manifest::from_path(&args.manifest).map_err(manifest_failure)?;
    let registry = Registry::load(&manifest.bundles, &SearchPath::new(&manifest.dir))
        .map_err(|e| Failure::many(exit::CONFIG_ERROR, e.0))?;
    if args.json {
        print_json(&listing_json(&manifest, &registry))?;
    } else {
        print_text(&listing_text(&manifest, &registry))?;
    }
    Ok(exit::SUCCESS)
}

/// A manifest error is a configuration error (exit 78): each issue with its
/// TOML line.
pub fn manifest_failure(e: ManifestError) -> Failure {
    Failure::many(exit::CONFIG_ERROR, e.render(Style::for_stderr()))
}

fn attribute_json(a: &AttrSpec) -> Value {
    json!({
        "name": a.name.as_str(),
        "type": a.ty.name(),
        "unit": a.unit.as_str(),
        "doc": a.doc.as_str(),
        "required": a.default.is_none(),
        "default": match &a.default { ROption::RSome(v) => serde_json::json!(v), ROption::RNone => Value::Null },
        "range": match a.range { ROption::RSome(r) => json!([r.min, r.max]), ROption::RNone => Value::Null },
        "len": if a.len == 0 { Value::Null } else { json!(a.len) },
        "len_is_multiple": a.len_is_multiple,
        "file": a.file,
        "choices": if a.choices.is_empty() {
            Value::Null
        } else {
            json!(a.choices.iter().map(|c| c.as_str()).collect::<Vec<_>>())
        },
    })
}

fn component_json(d: &ComponentDescriptor) -> Value {
    json!({
        "id": d.id.as_str(),
        "kind": d.kind.name(),
        "doc": d.doc.as_str(),
        "actuators": d.actuators.iter().map(|a| a.as_str()).collect::<Vec<_>>(),
        "requires": d.requires.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(),
        "provides": d.provides.iter().map(|c| json!({
            "name": c.name.as_str(), "len": c.len, "period_s": c.period_s, "unit": c.unit.as_str(),
            "display_only": c.display_only,
        })).collect::<Vec<_>>(),
        "attributes": d.attributes.iter().map(attribute_json).collect::<Vec<_>>(),
    })
}

fn bundle_json(b: &LoadedBundle) -> Value {
    json!({
        "name": b.name,
        "version": b.version,
        "plugin_api": b.api_version.to_string(),
        "rustc": b.rustc,
        "path": b.path.display().to_string(),
        "found_in": b.found_in.key(),
        "description": b.description,
        "components": b.components.iter().map(component_json).collect::<Vec<_>>(),
    })
}

fn listing_json(manifest: &Manifest, registry: &Registry) -> Value {
    json!({
        "manifest": manifest.file.display().to_string(),
        "platform": manifest.platform,
        "runtime_plugin_api": API_VERSION,
        "bundles": registry.bundles().iter().map(bundle_json).collect::<Vec<_>>(),
    })
}

fn attribute_text(a: &AttrSpec) -> String {
    let mut s = format!("{} ({}", a.name, a.ty);
    if a.len != 0 {
        if a.len_is_multiple {
            s += &format!(" of {}-tuples", a.len);
        } else {
            s += &format!("[{}]", a.len);
        }
    }
    if !a.unit.is_empty() {
        s += &format!(", {}", a.unit);
    }
    s += ")";
    match &a.default {
        ROption::RSome(v) => s += &format!(" default {v}"),
        ROption::RNone => s += " required",
    }
    if let ROption::RSome(r) = a.range {
        s += &format!(", range [{}, {}]", r.min, r.max);
    }
    if a.file {
        s += ", a file (relative: to the manifest)";
    }
    if !a.choices.is_empty() {
        let c: Vec<_> = a.choices.iter().map(|c| c.as_str()).collect();
        s += &format!(", one of: {}", c.join(", "));
    }
    if !a.doc.is_empty() {
        s += &format!(" — {}", a.doc);
    }
    s
}

fn listing_text(manifest: &Manifest, registry: &Registry) -> String {
    let mut s = format!(
        "platform {} (manifest {})\nruntime plugin-api {API_VERSION}\n",
        manifest.platform,
        manifest.file.display()
    );
    for b in registry.bundles() {
        s += &format!(
            "\nbundle {} {} (plugin-api {}, {})\n  file: {} (found in the {})\n",
            b.name,
            b.version,
            b.api_version,
            b.rustc,
            b.path.display(),
            b.found_in
        );
        if let Some(d) = &b.description {
            s += &format!("  {d}\n");
        }
        for d in &b.components {
            s += &format!("\n  {} {}", d.kind, d.id);
            if !d.doc.is_empty() {
                s += &format!(" — {}", d.doc);
            }
            s += "\n";
            if !d.actuators.is_empty() {
                let a: Vec<_> = d.actuators.iter().map(|a| a.as_str()).collect();
                s += &format!("    actuator: {}\n", a.join(", "));
            }
            if !d.requires.is_empty() {
                let r: Vec<_> = d.requires.iter().map(|c| c.name.as_str()).collect();
                s += &format!("    reads: {}\n", r.join(", "));
            }
            for c in d.provides.iter() {
                let display = if c.display_only { ", for display only" } else { "" };
                s += &format!(
                    "    publishes: {} ({} values, {}, every {} s{display})\n",
                    c.name, c.len, c.unit, c.period_s
                );
            }
            for a in d.attributes.iter() {
                s += &format!("    attribute {}\n", attribute_text(a));
            }
        }
    }
    s
}
