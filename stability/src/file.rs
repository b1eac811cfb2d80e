//! A stance described in a file (TOML), for `hubo stability check`:
//!
//! ```toml
//! mass = 48.0                 # kg
//! com = [0.02, 0.0, 0.85]     # m, in the stance's frame
//! gravity = [0.0, 0.0, -9.81] # m/s² (optional, this is the default)
//! edges = 4                   # friction pyramid edges (optional)
//!
//! [[body]]
//! name = "l_foot"
//! force_limit = 1000.0        # N, total normal force of its contacts
//! group = "feet"              # feet, palms, fingers or other (for per-group scales)
//!
//! [[contact]]
//! body = "l_foot"
//! position = [0.11, 0.1, 0.0]
//! normal = [0.0, 0.0, 1.0]    # into the robot (normalised here)
//! mu = 0.8
//! ```

use std::path::Path;

use nalgebra::Vector3;

use crate::stance::{Body, Contact, Group, Stance, Wrench, gravity_wrench};

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileBody {
    name: String,
    force_limit: f64,
    #[serde(default = "other")]
    group: String,
}

fn other() -> String {
    "other".into()
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileContact {
    body: String,
    position: [f64; 3],
    normal: [f64; 3],
    mu: f64,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    mass: f64,
    com: [f64; 3],
    #[serde(default = "default_gravity")]
    gravity: [f64; 3],
    #[serde(default = "default_edges")]
    edges: usize,
    #[serde(default)]
    body: Vec<FileBody>,
    #[serde(default)]
    contact: Vec<FileContact>,
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -crate::G]
}

fn default_edges() -> usize {
    4
}

pub use hubo_model::FileError;

/// A stance with its robot: what `hubo stability check` evaluates.
#[derive(Debug, Clone, PartialEq)]
pub struct StanceFile {
    /// Contacts and bodies.
    pub stance: Stance,
    /// Mass, kg.
    pub mass: f64,
    /// COM, m.
    pub com: Vector3<f64>,
    /// Gravity, m/s².
    pub gravity: Vector3<f64>,
}

impl StanceFile {
    /// Reads and checks `path`.
    pub fn load(path: &Path) -> Result<Self, FileError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| FileError::unreadable(&file, &e))?;
        Self::parse(&text, &file)
    }

    /// Parses and checks `text`; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, FileError> {
        let err = |line: usize, reason: String| FileError::new(file, line, reason);
        let f: File = toml::from_str(text).map_err(|e| {
            err(
                e.span().map_or(0, |s| hubo_model::line_of(text, s.start)),
                e.message().to_owned(),
            )
        })?;
        // The line of the n-th `[[table]]`, for errors about one entry.
        let line_of_entry = |table: &str, n: usize| {
            let header = format!("[[{table}]]");
            text.lines()
                .enumerate()
                .filter(|(_, l)| l.trim() == header)
                .nth(n)
                .map_or(0, |(i, _)| i + 1)
        };
        if !(f.mass.is_finite() && f.mass > 0.0) {
            return Err(err(0, format!("mass = {}: must be > 0 kg", f.mass)));
        }
        if !f.com.iter().chain(&f.gravity).all(|v| v.is_finite()) {
            return Err(err(0, "com and gravity must be finite".into()));
        }
        let mut bodies = Vec::new();
        for (n, b) in f.body.iter().enumerate() {
            let group = match b.group.as_str() {
                "feet" => Group::Feet,
                "palms" => Group::Palms,
                "fingers" => Group::Fingers,
                "other" => Group::Other,
                g => {
                    return Err(err(
                        line_of_entry("body", n),
                        format!("group = '{g}': must be feet, palms, fingers or other"),
                    ));
                }
            };
            if bodies.iter().any(|x: &Body| x.name == b.name) {
                return Err(err(
                    line_of_entry("body", n),
                    format!("name = '{}': a second body of that name", b.name),
                ));
            }
            bodies.push(Body {
                name: b.name.clone(),
                force_limit: b.force_limit,
                group,
            });
        }
        let mut contacts = Vec::new();
        for (n, c) in f.contact.iter().enumerate() {
            let Some(body) = bodies.iter().position(|b| b.name == c.body) else {
                return Err(err(
                    line_of_entry("contact", n),
                    format!("body = '{}': no [[body]] of that name", c.body),
                ));
            };
            let normal = Vector3::from(c.normal);
            if !(normal.norm() > 1e-9 && normal.iter().all(|v| v.is_finite())) {
                return Err(err(
                    line_of_entry("contact", n),
                    format!("normal = {:?}: must be a non-zero vector", c.normal),
                ));
            }
            contacts.push(Contact {
                position: Vector3::from(c.position),
                normal: normal.normalize(),
                mu: c.mu,
                body,
            });
        }
        let stance = Stance {
            bodies,
            contacts,
            edges: f.edges,
        };
        stance.validate().map_err(|e| {
            // Point at the entry the field names, e.g. contacts[3] or bodies[1].
            let s = e.to_string();
            let line = s
                .strip_prefix("contacts[")
                .or(s.strip_prefix("bodies["))
                .and_then(|r| r.split(']').next())
                .and_then(|i| i.parse::<usize>().ok())
                .map_or(0, |i| {
                    line_of_entry(
                        if s.starts_with("contacts") {
                            "contact"
                        } else {
                            "body"
                        },
                        i,
                    )
                });
            err(line, s)
        })?;
        Ok(Self {
            stance,
            mass: f.mass,
            com: Vector3::from(f.com),
            gravity: Vector3::from(f.gravity),
        })
    }

    /// The wrench the contacts must supply.
    pub fn required(&self) -> Wrench {
        -gravity_wrench(self.mass, &self.com, &self.gravity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "mass = 50.0\ncom = [0.0, 0.0, 0.8]\n\n[[body]]\nname = \"f\"\nforce_limit = 1000.0\ngroup = \"feet\"\n\n[[contact]]\nbody = \"f\"\nposition = [0.1, 0.0, 0.0]\nnormal = [0.0, 0.0, 2.0]\nmu = 0.5\n";

    #[test]
    fn a_good_file_loads_and_bad_ones_name_line_and_field() {
        let s = StanceFile::parse(GOOD, "s.toml").unwrap();
        assert_eq!(s.stance.contacts[0].normal, Vector3::z());
        assert!((s.required()[2] - 50.0 * crate::G).abs() < 1e-9);
        let e = StanceFile::parse(&GOOD.replace("mu = 0.5", "mu = -0.5"), "s.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml:9: contacts[0].mu = -0.5: must be 0-10"
        );
        let e =
            StanceFile::parse(&GOOD.replace("body = \"f\"", "body = \"g\""), "s.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml:9: body = 'g': no [[body]] of that name"
        );
        let e = StanceFile::parse(
            &GOOD.replace("mu = 0.5", "mu = 0.5\nfriction = 1"),
            "s.toml",
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("s.toml:14: unknown field `friction`"),
            "{e}"
        );
    }
}
