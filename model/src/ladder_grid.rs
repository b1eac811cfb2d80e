//! The thesis's grid of ladders (§5.2.2, Fig. 5.3): every incline and rung spacing of a range, each
//! a scene with that ladder in front of the robot — the input of the climbing sweep, one file per
//! ladder so that independent jobs (GNU parallel, Slurm array tasks) can each take one.
//!
//! The thesis gives the ranges as 70–90° by 1° and 20–35 cm by 1 cm, which is 21 × 16 = 336
//! ladders, and counts 756 ladders in its results; which grid made 756 it does not say, so the
//! default here is the grid its text describes.

use serde::Serialize;

use crate::SettingError;
use crate::scene::SceneError;
use crate::scene::{Floor, Ladder, Scene, Start};

/// A range of values: `from`, `from + step`, … up to `to` (inclusive, to within a thousandth of
/// a step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steps {
    /// The first value.
    pub from: f64,
    /// The last value.
    pub to: f64,
    /// The increment, > 0.
    pub step: f64,
}

impl Steps {
    /// The values; the error names `field` when the range is empty or absurd.
    pub fn values(&self, field: &'static str) -> Result<Vec<f64>, SettingError> {
        let Steps { from, to, step } = *self;
        if !(from.is_finite() && to.is_finite() && step.is_finite()) || step <= 0.0 || to < from {
            return Err(SettingError::new(
                field,
                format!("{from}:{to}:{step}"),
                "must be FROM:TO:STEP with FROM ≤ TO and STEP > 0",
            ));
        }
        let n = ((to - from) / step + 1e-3).floor() as usize + 1;
        if n > 10_000 {
            return Err(SettingError::new(
                field,
                format!("{from}:{to}:{step}"),
                "must give at most 10000 values",
            ));
        }
        // Rounded to a micro-unit, so that 0.2 + 3 × 0.01 is 0.23 in the files' names and values.
        Ok((0..n)
            .map(|i| ((from + step * i as f64) * 1e6).round() / 1e6)
            .collect())
    }
}

/// The grid's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSpec {
    /// Inclines from the floor, degrees.
    pub inclines_deg: Steps,
    /// Rung spacings along the ladder, m.
    pub spacings: Steps,
    /// The ladder's friction (the thesis: 0.4 for planning, 2.0 for the rubber pads it simulated).
    pub friction: f64,
    /// Rungs per ladder.
    pub rungs: u32,
}

impl Default for GridSpec {
    /// The thesis's grid (§5.2.2): 70–90° by 1°, 20–35 cm by 1 cm, friction 2.0, ten rungs.
    fn default() -> Self {
        Self {
            inclines_deg: Steps {
                from: 70.0,
                to: 90.0,
                step: 1.0,
            },
            spacings: Steps {
                from: 0.20,
                to: 0.35,
                step: 0.01,
            },
            friction: 2.0,
            rungs: 10,
        }
    }
}

/// One ladder of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct GridLadder {
    /// Its file name: `ladder-70deg-20cm.toml`.
    pub file: String,
    /// Incline, degrees.
    pub incline_deg: f64,
    /// Rung spacing, m.
    pub spacing: f64,
    /// The scene: the default floor and start, this ladder.
    pub scene: Scene,
}

/// The part of a scene a grid file holds (the rest is the default).
#[derive(Serialize)]
struct GridFile<'a> {
    floor: &'a Floor,
    ladder: &'a Ladder,
    start: &'a Start,
}

impl GridLadder {
    /// The scene file's text: a comment naming the ladder, then its TOML.
    pub fn toml(&self) -> String {
        let ladder = self
            .scene
            .ladder
            .as_ref()
            .expect("grid scenes have a ladder");
        let body = toml::to_string(&GridFile {
            floor: &self.scene.floor,
            ladder,
            start: &self.scene.start,
        })
        .expect("plain numbers serialize");
        format!(
            "# A ladder of the thesis's grid (§5.2.2): incline {}°, rung spacing {} m. Made by `hubo ladder grid`.\n{body}",
            self.incline_deg, self.spacing
        )
    }
}

/// Every ladder of `spec`, inclines outer, spacings inner; each scene checked as a scene file is.
pub fn ladder_grid(spec: &GridSpec) -> Result<Vec<GridLadder>, SceneError> {
    let inclines = spec.inclines_deg.values("inclines")?;
    let spacings = spec.spacings.values("spacings")?;
    let mut out = Vec::with_capacity(inclines.len() * spacings.len());
    let (robot, table) = (crate::Robot::drchubo(), crate::JointTable::drchubo());
    for &incline_deg in &inclines {
        for &spacing in &spacings {
            let mut scene = Scene {
                ladder: Some(Ladder {
                    incline_deg,
                    rung_spacing: spacing,
                    rungs: spec.rungs,
                    friction: spec.friction,
                    ..Ladder::default()
                }),
                ..Scene::default()
            };
            scene.validate()?;
            // The robot starts where its climb starts, standing before the ladder.
            scene.start = crate::climb::ready(&scene, &robot, &table)
                .map_err(|e| {
                    SettingError::new(
                        "start",
                        e,
                        "the robot must be able to stand before the ladder",
                    )
                })?
                .start;
            out.push(GridLadder {
                file: format!(
                    "ladder-{}deg-{}cm.toml",
                    fmt_number(incline_deg),
                    fmt_number(spacing * 100.0)
                ),
                incline_deg,
                spacing,
                scene,
            });
        }
    }
    Ok(out)
}

/// A number for a file name: no trailing zeros, `.` as `p` (`20`, `20p5`).
fn fmt_number(v: f64) -> String {
    let s = format!("{:.3}", (v * 1000.0).round() / 1000.0);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.replace('.', "p")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_thesis_grid_is_every_incline_by_every_spacing_and_each_file_reads_back() {
        let grid = ladder_grid(&GridSpec::default()).unwrap();
        assert_eq!(grid.len(), 21 * 16);
        assert_eq!(grid[0].file, "ladder-70deg-20cm.toml");
        assert_eq!(grid.last().unwrap().file, "ladder-90deg-35cm.toml");
        assert_eq!(
            grid[3].spacing, 0.23,
            "no drift from adding 0.01 three times"
        );
        let mut names: Vec<&str> = grid.iter().map(|g| g.file.as_str()).collect();
        names.dedup();
        assert_eq!(names.len(), grid.len(), "file names are unique");
        for g in &grid {
            let back = Scene::parse(&g.toml(), &g.file).unwrap();
            assert_eq!(back, g.scene, "{}", g.file);
        }
    }

    #[test]
    fn bad_ranges_and_impossible_ladders_are_refused_by_name() {
        let bad = GridSpec {
            spacings: Steps {
                from: 0.3,
                to: 0.2,
                step: 0.01,
            },
            ..GridSpec::default()
        };
        let e = ladder_grid(&bad).unwrap_err().to_string();
        assert!(e.contains("spacings") && e.contains("0.3:0.2:0.01"), "{e}");
        let steep = GridSpec {
            inclines_deg: Steps {
                from: 80.0,
                to: 95.0,
                step: 5.0,
            },
            ..GridSpec::default()
        };
        let e = ladder_grid(&steep).unwrap_err().to_string();
        assert!(e.contains("ladder.incline_deg") && e.contains("95"), "{e}");
        assert_eq!(fmt_number(20.5), "20p5");
    }
}
