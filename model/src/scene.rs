//! Scenes as plain data: a floor, optionally stairs and a ladder built from parameters, and a
//! start pose. The simulator turns the primitives into colliders; pictures and the stability
//! process use them without any physics engine.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::robot::ShapeKind;
use crate::{FileError, SettingError};

/// A scene file (TOML). Every table and key is optional; defaults in brackets.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// The floor (always present).
    pub floor: Floor,
    /// Stairs ahead of the robot.
    pub stairs: Option<Stairs>,
    /// A ladder ahead of the robot.
    pub ladder: Option<Ladder>,
    /// Where the robot starts.
    pub start: Start,
    /// Loose bars (free bodies): things to grip and carry.
    pub bars: Vec<Bar>,
}

/// `[[bars]]`: a loose bar, a free body with its own mass — e.g. a 4 cm bar in the hand standing
/// for a rung or a handle with a hanging load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bar {
    /// Centre x, y, z in the world, m.
    pub center: [f64; 3],
    /// Diameter, m [0.04].
    pub diameter: f64,
    /// Length, m [0.12].
    pub length: f64,
    /// Which world axis the bar lies along at the start: "x", "y" or "z" ["y"].
    pub axis: String,
    /// Mass, kg (the bar and whatever hangs from it) [1.0].
    pub mass: f64,
    /// Friction [2.0].
    pub friction: f64,
}

impl Default for Bar {
    fn default() -> Self {
        Self {
            center: [0.0; 3],
            diameter: 0.04,
            length: 0.12,
            axis: "y".into(),
            mass: 1.0,
            friction: 2.0,
        }
    }
}

/// `[floor]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Floor {
    /// Friction coefficient [2.0, the thesis's rubber pads].
    pub friction: f64,
}

impl Default for Floor {
    fn default() -> Self {
        Self { friction: 2.0 }
    }
}

/// `[stairs]`: the scaled OSHA stair of thesis Table 4.2 by default. Steps go up along +x.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stairs {
    /// Distance from the origin to the first riser, m [0.4].
    pub distance: f64,
    /// Number of steps [5].
    pub steps: u32,
    /// Rise per step, m [0.195].
    pub rise: f64,
    /// Tread depth per step, m [0.221].
    pub tread: f64,
    /// Depth of the top step, m: a landing to stand on [absent: a tread's].
    pub landing: Option<f64>,
    /// Width, m [0.8].
    pub width: f64,
    /// Handrail height above the step nosing line, m [0.65]; 0 = no handrails.
    pub handrail_height: f64,
    /// Friction [2.0].
    pub friction: f64,
}

impl Default for Stairs {
    fn default() -> Self {
        Self {
            distance: 0.4,
            steps: 5,
            rise: 0.195,
            tread: 0.221,
            landing: None,
            width: 0.8,
            handrail_height: 0.65,
            friction: 2.0,
        }
    }
}

/// `[ladder]`: rungs between two stringers, leaning away from the robot along +x.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ladder {
    /// Distance from the origin to the ladder's foot, m [0.4].
    pub distance: f64,
    /// Incline from the floor, degrees, 60–90 [75].
    pub incline_deg: f64,
    /// Spacing between rungs along the ladder, m [0.3].
    pub rung_spacing: f64,
    /// Rung diameter, m [0.04].
    pub rung_diameter: f64,
    /// Stringer spacing (centre to centre), m [0.65].
    pub stringer_spacing: f64,
    /// Number of rungs [10].
    pub rungs: u32,
    /// Friction [2.0].
    pub friction: f64,
}

impl Default for Ladder {
    fn default() -> Self {
        Self {
            distance: 0.4,
            incline_deg: 75.0,
            rung_spacing: 0.3,
            rung_diameter: 0.04,
            stringer_spacing: 0.65,
            rungs: 10,
            friction: 2.0,
        }
    }
}

/// `[start]`: the robot's start pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Start {
    /// Pelvis position x, y, z (m) and roll, pitch, yaw (rad); absent = standing at home on the
    /// floor at the origin.
    pub base: Option<[f64; 6]>,
    /// Joint angles by Hubo-ACH name, rad; others start at 0.
    pub joints: BTreeMap<String, f64>,
}

impl Start {
    /// The start at joint angles `q` (the joints of `table` that are not 0, by name) with the
    /// pelvis at `base` (x, y, z, roll, pitch, yaw).
    pub fn at(table: &crate::JointTable, q: &[f64; hubo_ipc::NUM_SLOTS], base: [f64; 6]) -> Self {
        let joints = q
            .iter()
            .enumerate()
            .filter(|(s, v)| table.limits(*s).is_some() && **v != 0.0)
            .map(|(s, v)| (hubo_ipc::JOINT_NAMES[s].to_owned(), *v))
            .collect();
        Self {
            base: Some(base),
            joints,
        }
    }
}

/// One static primitive of a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneShape {
    /// What it is (for pictures and tests).
    pub part: ScenePart,
    /// The primitive.
    pub kind: ShapeKind,
    /// Its pose in the world.
    pub pose: Isometry3<f64>,
    /// Friction coefficient.
    pub friction: f64,
}

/// Which part of a scene a shape belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScenePart {
    /// The floor slab (top at z = 0).
    Floor,
    /// Step `n` (0 = lowest).
    Step(u32),
    /// A handrail.
    Handrail,
    /// Rung `n` (0 = lowest).
    Rung(u32),
    /// A stringer.
    Stringer,
}

/// An impossible scene: where in its file, or which field, value and limit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// Unreadable file or bad TOML (the message names the key).
    #[error(transparent)]
    File(#[from] FileError),
    /// A value outside its range.
    #[error(transparent)]
    Setting(#[from] SettingError),
}

fn check(
    field: &'static str,
    v: f64,
    lo: f64,
    hi: f64,
    limit: &'static str,
) -> Result<(), SceneError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SettingError::new(field, v, limit).into())
    }
}

fn count(
    field: &'static str,
    v: u32,
    lo: u32,
    hi: u32,
    limit: &'static str,
) -> Result<(), SceneError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(SettingError::new(field, v, limit).into())
    }
}

fn pose(x: f64, y: f64, z: f64, pitch: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(0.0, pitch, 0.0),
    )
}

impl Scene {
    /// Reads and checks a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| FileError::unreadable(&file, &e))?;
        Self::parse(&text, &file)
    }

    /// Parses and checks TOML text.
    pub fn parse(text: &str, file: &str) -> Result<Self, SceneError> {
        let scene: Scene = toml::from_str(text).map_err(|e| FileError::toml(file, text, &e))?;
        scene.validate()?;
        Ok(scene)
    }

    /// Checks every value against its range.
    pub fn validate(&self) -> Result<(), SceneError> {
        check(
            "floor.friction",
            self.floor.friction,
            0.0,
            10.0,
            "must be between 0 and 10",
        )?;
        if let Some(s) = &self.stairs {
            check(
                "stairs.distance",
                s.distance,
                0.0,
                20.0,
                "must be between 0 and 20 m",
            )?;
            count("stairs.steps", s.steps, 1, 100, "must be 1-100")?;
            check(
                "stairs.rise",
                s.rise,
                0.01,
                0.5,
                "must be between 0.01 and 0.5 m",
            )?;
            check(
                "stairs.tread",
                s.tread,
                0.05,
                1.0,
                "must be between 0.05 and 1 m",
            )?;
            if let Some(l) = s.landing {
                check(
                    "stairs.landing",
                    l,
                    0.05,
                    10.0,
                    "must be between 0.05 and 10 m",
                )?;
            }
            check(
                "stairs.width",
                s.width,
                0.2,
                10.0,
                "must be between 0.2 and 10 m",
            )?;
            check(
                "stairs.handrail_height",
                s.handrail_height,
                0.0,
                2.0,
                "must be between 0 (none) and 2 m",
            )?;
            check(
                "stairs.friction",
                s.friction,
                0.0,
                10.0,
                "must be between 0 and 10",
            )?;
        }
        if let Some(l) = &self.ladder {
            check(
                "ladder.distance",
                l.distance,
                0.0,
                20.0,
                "must be between 0 and 20 m",
            )?;
            check(
                "ladder.incline_deg",
                l.incline_deg,
                60.0,
                90.0,
                "must be between 60 and 90 degrees",
            )?;
            check(
                "ladder.rung_spacing",
                l.rung_spacing,
                0.1,
                1.0,
                "must be between 0.1 and 1 m",
            )?;
            check(
                "ladder.rung_diameter",
                l.rung_diameter,
                0.005,
                0.2,
                "must be between 0.005 and 0.2 m",
            )?;
            if l.rung_diameter >= l.rung_spacing {
                return Err(SceneError::Setting(SettingError {
                    key: "ladder.rung_diameter",
                    value: l.rung_diameter.to_string(),
                    limit: "must be smaller than ladder.rung_spacing",
                }));
            }
            check(
                "ladder.stringer_spacing",
                l.stringer_spacing,
                0.2,
                2.0,
                "must be between 0.2 and 2 m",
            )?;
            count("ladder.rungs", l.rungs, 1, 100, "must be 1-100")?;
            check(
                "ladder.friction",
                l.friction,
                0.0,
                10.0,
                "must be between 0 and 10",
            )?;
        }
        for b in &self.bars {
            for v in b.center {
                check(
                    "bars.center",
                    v,
                    -100.0,
                    100.0,
                    "must be finite and within ±100 m",
                )?;
            }
            check(
                "bars.diameter",
                b.diameter,
                0.005,
                0.5,
                "must be between 0.005 and 0.5 m",
            )?;
            check(
                "bars.length",
                b.length,
                0.01,
                5.0,
                "must be between 0.01 and 5 m",
            )?;
            if !["x", "y", "z"].contains(&b.axis.as_str()) {
                return Err(SceneError::Setting(SettingError {
                    key: "bars.axis",
                    value: b.axis.clone(),
                    limit: "must be \"x\", \"y\" or \"z\"",
                }));
            }
            check(
                "bars.mass",
                b.mass,
                0.001,
                1000.0,
                "must be between 0.001 and 1000 kg",
            )?;
            check(
                "bars.friction",
                b.friction,
                0.0,
                10.0,
                "must be between 0 and 10",
            )?;
        }
        if let Some(b) = &self.start.base {
            for v in b {
                check(
                    "start.base",
                    *v,
                    -100.0,
                    100.0,
                    "must be finite and within ±100",
                )?;
            }
        }
        for (name, v) in &self.start.joints {
            if hubo_ipc::slot_of(name).is_none() {
                return Err(SceneError::Setting(SettingError {
                    key: "start.joints",
                    value: name.clone(),
                    limit: "is not a Hubo-ACH joint name",
                }));
            }
            check(
                "start.joints",
                *v,
                -std::f64::consts::TAU,
                std::f64::consts::TAU,
                "must be within ±2π rad",
            )?;
        }
        Ok(())
    }

    /// Every static primitive, floor first.
    pub fn shapes(&self) -> Vec<SceneShape> {
        let mut out = vec![SceneShape {
            part: ScenePart::Floor,
            kind: ShapeKind::Cuboid(Vector3::new(10.0, 10.0, 0.05)),
            pose: pose(0.0, 0.0, -0.05, 0.0),
            friction: self.floor.friction,
        }];
        if let Some(s) = &self.stairs {
            for n in 0..s.steps {
                // Solid blocks from the floor up to each step's top, so nothing can fall through.
                let top = s.rise * f64::from(n + 1);
                let x0 = s.distance + s.tread * f64::from(n);
                let depth = match s.landing {
                    Some(l) if n + 1 == s.steps => l,
                    _ => s.tread,
                };
                out.push(SceneShape {
                    part: ScenePart::Step(n),
                    kind: ShapeKind::Cuboid(Vector3::new(depth / 2.0, s.width / 2.0, top / 2.0)),
                    pose: pose(x0 + depth / 2.0, 0.0, top / 2.0, 0.0),
                    friction: s.friction,
                });
            }
            if s.handrail_height > 0.0 {
                // Rails parallel to the nosing line, at handrail_height above it, on both sides.
                let run = s.tread * f64::from(s.steps);
                let climb = s.rise * f64::from(s.steps);
                let angle = climb.atan2(run);
                let length = (run * run + climb * climb).sqrt();
                for side in [-1.0, 1.0] {
                    out.push(SceneShape {
                        part: ScenePart::Handrail,
                        kind: ShapeKind::Cylinder {
                            radius: 0.02,
                            length,
                        },
                        pose: pose(
                            s.distance + run / 2.0,
                            side * s.width / 2.0,
                            climb / 2.0 + s.handrail_height,
                            std::f64::consts::FRAC_PI_2 - angle,
                        ),
                        friction: s.friction,
                    });
                }
            }
        }
        if let Some(l) = &self.ladder {
            let a = l.incline_deg.to_radians();
            let along = Vector3::new(a.cos(), 0.0, a.sin()); // up the ladder
            let length = l.rung_spacing * f64::from(l.rungs + 1);
            for n in 0..l.rungs {
                let c = along * (l.rung_spacing * f64::from(n + 1));
                out.push(SceneShape {
                    part: ScenePart::Rung(n),
                    kind: ShapeKind::Cylinder {
                        radius: l.rung_diameter / 2.0,
                        length: l.stringer_spacing,
                    },
                    pose: Isometry3::from_parts(
                        Translation3::new(l.distance + c.x, 0.0, c.z),
                        UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                    ),
                    friction: l.friction,
                });
            }
            for side in [-1.0, 1.0] {
                let c = along * (length / 2.0);
                out.push(SceneShape {
                    part: ScenePart::Stringer,
                    kind: ShapeKind::Cuboid(Vector3::new(0.02, 0.02, length / 2.0)),
                    // Behind the rungs' centre line, so hands and feet reach the rungs first.
                    pose: pose(
                        l.distance + c.x + 0.03 * a.sin(),
                        side * (l.stringer_spacing / 2.0 + 0.02),
                        c.z - 0.03 * a.cos(),
                        std::f64::consts::FRAC_PI_2 - a,
                    ),
                    friction: l.friction,
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_scene_survives_its_trip_through_the_scene_channel_as_toml() {
        // hubod publishes the scene as TOML text; viewers parse it back.
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim-backend/scenes");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let scene = Scene::load(&path).unwrap();
            let text = toml::to_string(&scene).unwrap();
            assert_eq!(
                Scene::parse(&text, "channel").unwrap(),
                scene,
                "{}",
                path.display()
            );
            n += 1;
        }
        assert!(n >= 3, "{n} scenes in {}", dir.display());
        let bars = Scene {
            bars: vec![Bar::default(); 2],
            ..Scene::default()
        };
        let text = toml::to_string(&bars).unwrap();
        assert_eq!(Scene::parse(&text, "channel").unwrap(), bars);
    }

    #[test]
    fn stairs_follow_their_parameters() {
        let scene = Scene {
            stairs: Some(Stairs::default()),
            ..Scene::default()
        };
        let steps: Vec<SceneShape> = scene
            .shapes()
            .into_iter()
            .filter(|s| matches!(s.part, ScenePart::Step(_)))
            .collect();
        assert_eq!(steps.len(), 5);
        for (n, s) in steps.iter().enumerate() {
            let ShapeKind::Cuboid(h) = s.kind else {
                panic!()
            };
            let top = s.pose.translation.z + h.z;
            let front = s.pose.translation.x - h.x;
            assert!(
                (top - 0.195 * (n as f64 + 1.0)).abs() < 1e-12,
                "step {n} top {top}"
            );
            assert!(
                (front - (0.4 + 0.221 * n as f64)).abs() < 1e-12,
                "step {n} riser at {front}"
            );
            assert!((2.0 * h.y - 0.8).abs() < 1e-12);
        }
    }

    #[test]
    fn rungs_follow_their_parameters() {
        let l = Ladder {
            incline_deg: 70.0,
            rung_spacing: 0.25,
            rungs: 6,
            ..Ladder::default()
        };
        let scene = Scene {
            ladder: Some(l.clone()),
            ..Scene::default()
        };
        let rungs: Vec<SceneShape> = scene
            .shapes()
            .into_iter()
            .filter(|s| matches!(s.part, ScenePart::Rung(_)))
            .collect();
        assert_eq!(rungs.len(), 6);
        for w in rungs.windows(2) {
            let d = w[1].pose.translation.vector - w[0].pose.translation.vector;
            assert!((d.norm() - 0.25).abs() < 1e-12);
            assert!((d.z.atan2(d.x).to_degrees() - 70.0).abs() < 1e-9);
        }
        let ShapeKind::Cylinder { radius, length } = rungs[0].kind else {
            panic!()
        };
        assert_eq!((radius, length), (0.02, 0.65));
        // The rung's axis is horizontal, across the ladder (along y).
        let axis = rungs[0].pose.rotation * Vector3::z();
        assert!((axis.y.abs() - 1.0).abs() < 1e-12, "{axis}");
    }

    #[test]
    fn impossible_scenes_name_the_field() {
        for (text, field) in [
            ("[ladder]\nincline_deg = 95\n", "ladder.incline_deg"),
            ("[ladder]\nrung_spacing = -0.3\n", "ladder.rung_spacing"),
            ("[stairs]\nrise = -0.1\n", "stairs.rise"),
            ("[stairs]\nsteps = 0\n", "stairs.steps"),
            ("[start]\njoints = { XYZ = 1.0 }\n", "start.joints"),
            ("[[bars]]\nmass = -1.0\n", "bars.mass"),
            ("[[bars]]\ndiameter = 0\n", "bars.diameter"),
            ("[[bars]]\naxis = \"w\"\n", "bars.axis"),
        ] {
            let e = Scene::parse(text, "s.toml").unwrap_err();
            assert!(e.to_string().starts_with(field), "{text}: {e}");
        }
        let e = Scene::parse("[ladder]\nrung_spacin = 0.3\n", "s.toml").unwrap_err();
        assert!(e.to_string().contains("rung_spacin"), "{e}");
        assert!(Scene::parse("", "s.toml").is_ok());
    }
}
