//! Prints a scene's static shapes and start pose as JSON, for other simulators (the MuJoCo
//! baseline of BENCHMARKS.md §3 builds the same world from it).
//!
//!     cargo run -p hubo-model --example scene_json -- sim-backend/scenes/ladder-on-rung.toml

use hubo_model::Scene;
use hubo_model::robot::ShapeKind;
use serde_json::json;

fn main() {
    let scene = match std::env::args().nth(1) {
        Some(path) => Scene::load(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{e}")),
        None => Scene::default(),
    };
    let shapes: Vec<_> = scene
        .shapes()
        .iter()
        .map(|s| {
            let t = s.pose.translation.vector;
            let q = s.pose.rotation;
            let geometry = match s.kind {
                ShapeKind::Cuboid(h) => json!({ "box": [h.x, h.y, h.z] }),
                ShapeKind::Cylinder { radius, length } => json!({ "cylinder": [radius, length / 2.0] }),
                ShapeKind::Capsule { radius, length } => json!({ "capsule": [radius, length / 2.0] }),
                ShapeKind::Sphere(r) => json!({ "sphere": [r] }),
            };
            json!({ "part": format!("{:?}", s.part), "geometry": geometry, "pos": [t.x, t.y, t.z], "quat_wxyz": [q.w, q.i, q.j, q.k], "friction": s.friction })
        })
        .collect();
    println!(
        "{}",
        json!({ "shapes": shapes, "start": { "base": scene.start.base, "joints": scene.start.joints } })
    );
}
