//! Parse arbitrary bytes as a scenario, resolved against the beliefs of the
//! seed actions (a bottle on a table), and render every issue. Nothing may
//! panic, and a scenario that is refused says at least one thing about why.
#![no_main]

use eima_runtime::scenario::{Scenario, ScenarioError};
use eima_runtime::translate::{World, WorldObject, WorldObstacle};
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use std::sync::OnceLock;

fn beliefs() -> &'static World {
    static BELIEFS: OnceLock<World> = OnceLock::new();
    BELIEFS.get_or_init(|| World {
        objects: vec![WorldObject {
            name: "bottle".into(),
            position: [0.45, 0.0, 0.08],
            orientation: [0.0, 0.0, 0.0, 1.0],
            mass: 0.5,
            size: [0.05, 0.05, 0.16],
        }],
        obstacles: vec![WorldObstacle {
            name: "table".into(),
            position: [0.45, 0.0, -0.01],
            orientation: [0.0, 0.0, 0.0, 1.0],
            size: [0.8, 1.2, 0.02],
        }],
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    match Scenario::from_str(text, Path::new("/fuzz/scenario.toml"), beliefs()) {
        Ok(scenario) => {
            let _ = scenario.world.to_json();
        }
        Err(e) => {
            if let ScenarioError::Invalid { issues, .. } = &e {
                assert!(!issues.is_empty());
            }
            assert!(!e.to_string().is_empty());
        }
    }
});
