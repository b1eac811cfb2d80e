//! Generates `model/data/drchubo.urdf`, our own DRC-Hubo-class robot, from the figures below and
//! the joint table's limits. The file is committed; a test checks it matches this generator, and
//! `HUBO_REGENERATE_URDF=1 cargo test -p hubo-model` rewrites it after a change here.
//!
//! Frames follow Hubo's convention (thesis §3.2.1, Table 6.6): x forward, y left, z up, every body
//! in the home pose (all joints 0: standing straight, arms down, hands pointing forward).
//!
//! Sources: link lengths and masses from thesis Table 6.1 (torso 290 mm / 12 kg = pelvis 3 kg +
//! upper torso 9 kg; upper and lower leg 350 mm, 5.1 and 4.0 kg; foot 220 × 110 mm, 2.2 kg; upper
//! and lower arm 250 mm, 3.5 and 2 kg); ankle-to-sole 140 mm and the palm contact 100 mm ahead of
//! the wrist-pitch joint from Table 6.6. Everything else (widths, radii, hand, fingers, the
//! 0.05 kg links between intersecting hinges, the head) is a round number of ours. Inertias come
//! from the primitive shapes. Total ≈ 48 kg (§6.2).

use std::fmt::Write;

use crate::JointTable;
use hubo_ipc::slot_of;

/// A collision/visual primitive, in its link's frame.
#[derive(Clone, Copy)]
enum Shape {
    /// Full side lengths.
    Box([f64; 3]),
    /// Radius and length, axis along z of `rpy`-rotated frame.
    Cylinder(f64, f64),
}

impl Shape {
    /// Diagonal inertia of a solid of mass `m`, about its centre, in its own frame.
    fn inertia(self, m: f64) -> [f64; 3] {
        match self {
            Shape::Box([a, b, c]) => [
                m * (b * b + c * c) / 12.0,
                m * (a * a + c * c) / 12.0,
                m * (a * a + b * b) / 12.0,
            ],
            Shape::Cylinder(r, h) => {
                let t = m * (3.0 * r * r + h * h) / 12.0;
                [t, t, m * r * r / 2.0]
            }
        }
    }
}

struct Body {
    name: String,
    mass: f64,
    /// Shape and its pose (xyz, rpy) in the link frame; the inertia is the shape's.
    shape: Option<(Shape, [f64; 3], [f64; 3])>,
}

struct Joint {
    name: String,
    kind: &'static str,
    parent: String,
    child: String,
    xyz: [f64; 3],
    axis: [f64; 3],
    /// (master joint, multiplier) for finger phalanges driven by one channel.
    mimic: Option<(String, f64)>,
}

/// Mass of the small links that join two hinges whose axes meet (hip, shoulder, wrist, ankle).
const JOINT_LINK_MASS: f64 = 0.05;
const JOINT_LINK_RADIUS: f64 = 0.03;

/// Height of the pelvis centre above the floor when standing at home, m.
pub const HOME_PELVIS_HEIGHT: f64 = 0.05 + 0.35 + 0.35 + 0.14;

/// Generates the URDF text.
pub fn generate(table: &JointTable) -> String {
    let mut bodies: Vec<Body> = Vec::new();
    let mut joints: Vec<Joint> = Vec::new();
    let mut body = |name: &str, mass: f64, shape: Option<(Shape, [f64; 3], [f64; 3])>| {
        bodies.push(Body {
            name: name.to_owned(),
            mass,
            shape,
        });
    };
    let cyl_z = [0.0, 0.0, 0.0];
    let cyl_x = [0.0, std::f64::consts::FRAC_PI_2, 0.0];
    let cyl_y = [std::f64::consts::FRAC_PI_2, 0.0, 0.0];

    body(
        "pelvis",
        3.0,
        Some((Shape::Box([0.16, 0.26, 0.10]), [0.0; 3], [0.0; 3])),
    );
    body("imu", 0.0, None);
    body(
        "torso",
        9.0,
        Some((Shape::Box([0.20, 0.30, 0.29]), [0.0, 0.0, 0.15], [0.0; 3])),
    );
    body(
        "head",
        0.6,
        Some((Shape::Box([0.14, 0.14, 0.14]), [0.0, 0.0, 0.39], [0.0; 3])),
    );
    let fixed = |parent: &str, child: &str, xyz: [f64; 3]| Joint {
        name: format!("{child}_fixed"),
        kind: "fixed",
        parent: parent.into(),
        child: child.into(),
        xyz,
        axis: [1.0, 0.0, 0.0],
        mimic: None,
    };
    let hinge = |name: &str, parent: &str, child: &str, xyz: [f64; 3], axis: [f64; 3]| Joint {
        name: name.into(),
        kind: "revolute",
        parent: parent.into(),
        child: child.into(),
        xyz,
        axis,
        mimic: None,
    };
    joints.push(fixed("pelvis", "imu", [0.0; 3]));
    joints.push(hinge(
        "WST",
        "pelvis",
        "torso",
        [0.0, 0.0, 0.05],
        [0.0, 0.0, 1.0],
    ));
    joints.push(fixed("torso", "head", [0.0; 3]));

    let jl = || Some((Shape::Box([JOINT_LINK_RADIUS; 3]), [0.0; 3], [0.0; 3]));
    for (side, s, y) in [("l", "L", 1.0), ("r", "R", -1.0)] {
        // ---- arm ----
        let sh_p = format!("{side}_shoulder_pitch");
        let sh_r = format!("{side}_shoulder_roll");
        let upper = format!("{side}_upper_arm");
        let fore = format!("{side}_forearm");
        let wr_y = format!("{side}_wrist_yaw");
        let wr_r = format!("{side}_wrist_roll");
        let hand = format!("{side}_hand");
        body(&sh_p, JOINT_LINK_MASS, jl());
        body(&sh_r, JOINT_LINK_MASS, jl());
        body(
            &upper,
            3.5,
            Some((Shape::Cylinder(0.045, 0.23), [0.0, 0.0, -0.125], cyl_z)),
        );
        body(
            &fore,
            2.0,
            Some((Shape::Cylinder(0.04, 0.23), [0.0, 0.0, -0.14], cyl_z)),
        );
        body(&wr_y, JOINT_LINK_MASS, jl());
        body(&wr_r, JOINT_LINK_MASS, jl());
        // The hand points forward from the wrist (Table 6.6: palm contact 100 mm ahead of it).
        body(
            &hand,
            0.3,
            Some((Shape::Box([0.12, 0.03, 0.08]), [0.10, 0.0, 0.0], [0.0; 3])),
        );
        joints.push(hinge(
            &format!("{s}SP"),
            "torso",
            &sh_p,
            [0.0, 0.22 * y, 0.25],
            [0.0, 1.0, 0.0],
        ));
        joints.push(hinge(
            &format!("{s}SR"),
            &sh_p,
            &sh_r,
            [0.0; 3],
            [1.0, 0.0, 0.0],
        ));
        joints.push(hinge(
            &format!("{s}SY"),
            &sh_r,
            &upper,
            [0.0; 3],
            [0.0, 0.0, 1.0],
        ));
        joints.push(hinge(
            &format!("{s}EB"),
            &upper,
            &fore,
            [0.0, 0.0, -0.25],
            [0.0, 1.0, 0.0],
        ));
        joints.push(hinge(
            &format!("{s}WY"),
            &fore,
            &wr_y,
            [0.0, 0.0, -0.28],
            [0.0, 0.0, 1.0],
        ));
        joints.push(hinge(
            &format!("{s}WR"),
            &wr_y,
            &wr_r,
            [0.0; 3],
            [1.0, 0.0, 0.0],
        ));
        joints.push(hinge(
            &format!("{s}WP"),
            &wr_r,
            &hand,
            [0.0; 3],
            [0.0, 1.0, 0.0],
        ));
        // Palm pad on the inner face (toward the body), FT frame at the wrist.
        let pad = format!("{side}_palm_pad");
        body(
            &pad,
            0.02,
            Some((Shape::Box([0.10, 0.005, 0.07]), [0.0; 3], [0.0; 3])),
        );
        joints.push(fixed(&hand, &pad, [0.10, -0.0175 * y, 0.0]));
        let ft = format!("{side}_wrist_ft");
        body(&ft, 0.0, None);
        joints.push(fixed(&hand, &ft, [0.0; 3]));
        // Fingers: two on the front edge driven by xF1, a thumb at the back of the palm driven by
        // xF2; each of two phalanges; positive = closing toward the palm.
        let close = [0.0, 0.0, -y]; // curl toward the palm side (-y·side)
        let phalanx = Shape::Cylinder(0.008, 0.035);
        for (finger, z) in [("a", 0.02), ("b", -0.02)] {
            let prox = format!("{side}_finger_{finger}_proximal");
            let dist = format!("{side}_finger_{finger}_distal");
            body(&prox, 0.015, Some((phalanx, [0.0225, 0.0, 0.0], cyl_x)));
            body(&dist, 0.015, Some((phalanx, [0.0225, 0.0, 0.0], cyl_x)));
            let master = format!("{s}F1");
            let mut j = hinge(
                if finger == "a" { &master } else { "" },
                &hand,
                &prox,
                [0.165, 0.0, z],
                close,
            );
            if finger != "a" {
                j.name = format!("{s}F1_{finger}_proximal");
                j.mimic = Some((master.clone(), 1.0));
            }
            joints.push(j);
            let mut j = hinge(
                &format!("{s}F1_{finger}_distal"),
                &prox,
                &dist,
                [0.045, 0.0, 0.0],
                close,
            );
            j.mimic = Some((master, 1.0));
            joints.push(j);
        }
        let prox = format!("{side}_thumb_proximal");
        let dist = format!("{side}_thumb_distal");
        body(
            &prox,
            0.015,
            Some((phalanx, [0.0, -0.0225 * y, 0.0], cyl_y)),
        );
        body(
            &dist,
            0.015,
            Some((phalanx, [0.0, -0.0225 * y, 0.0], cyl_y)),
        );
        // The thumb sticks out of the palm side and curls forward, toward the fingers.
        let thumb_close = [0.0, 0.0, y];
        joints.push(hinge(
            &format!("{s}F2"),
            &hand,
            &prox,
            [0.06, -0.02 * y, 0.0],
            thumb_close,
        ));
        let mut j = hinge(
            &format!("{s}F2_distal"),
            &prox,
            &dist,
            [0.0, -0.045 * y, 0.0],
            thumb_close,
        );
        j.mimic = Some((format!("{s}F2"), 1.0));
        joints.push(j);

        // ---- leg ----
        let hip_y = format!("{side}_hip_yaw");
        let hip_r = format!("{side}_hip_roll");
        let thigh = format!("{side}_thigh");
        let shank = format!("{side}_shank");
        let ank_p = format!("{side}_ankle_pitch");
        let foot = format!("{side}_foot");
        body(&hip_y, JOINT_LINK_MASS, jl());
        body(&hip_r, JOINT_LINK_MASS, jl());
        body(
            &thigh,
            5.1,
            Some((Shape::Cylinder(0.06, 0.31), [0.0, 0.0, -0.175], cyl_z)),
        );
        body(
            &shank,
            4.0,
            Some((Shape::Cylinder(0.05, 0.31), [0.0, 0.0, -0.175], cyl_z)),
        );
        body(&ank_p, JOINT_LINK_MASS, jl());
        body(
            &foot,
            2.2,
            Some((Shape::Box([0.22, 0.11, 0.04]), [0.0, 0.0, -0.11], [0.0; 3])),
        );
        joints.push(hinge(
            &format!("{s}HY"),
            "pelvis",
            &hip_y,
            [0.0, 0.0885 * y, -0.05],
            [0.0, 0.0, 1.0],
        ));
        joints.push(hinge(
            &format!("{s}HR"),
            &hip_y,
            &hip_r,
            [0.0; 3],
            [1.0, 0.0, 0.0],
        ));
        joints.push(hinge(
            &format!("{s}HP"),
            &hip_r,
            &thigh,
            [0.0; 3],
            [0.0, 1.0, 0.0],
        ));
        joints.push(hinge(
            &format!("{s}KN"),
            &thigh,
            &shank,
            [0.0, 0.0, -0.35],
            [0.0, 1.0, 0.0],
        ));
        joints.push(hinge(
            &format!("{s}AP"),
            &shank,
            &ank_p,
            [0.0, 0.0, -0.35],
            [0.0, 1.0, 0.0],
        ));
        joints.push(hinge(
            &format!("{s}AR"),
            &ank_p,
            &foot,
            [0.0; 3],
            [1.0, 0.0, 0.0],
        ));
        // Sole pad 220 × 110 mm, its bottom 140 mm below the ankle (Table 6.6).
        let pad = format!("{side}_foot_pad");
        body(
            &pad,
            0.1,
            Some((Shape::Box([0.22, 0.11, 0.01]), [0.0; 3], [0.0; 3])),
        );
        joints.push(fixed(&foot, &pad, [0.0, 0.0, -0.135]));
        let ft = format!("{side}_ankle_ft");
        body(&ft, 0.0, None);
        joints.push(fixed(&foot, &ft, [0.0; 3]));
    }

    let mut out = String::new();
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        out,
        "<!-- hubo-rs DRC-Hubo-class robot. Generated by model/src/drchubo_urdf.rs: edit that, not this. -->"
    );
    let _ = writeln!(
        out,
        "<!-- Our own model (BSD-3): figures from R. Ellenberg 2014, Tables 6.1 and 6.6; the rest round numbers. -->"
    );
    let _ = writeln!(out, "<robot name=\"drchubo\">");
    for b in &bodies {
        let _ = writeln!(out, "  <link name=\"{}\">", b.name);
        if b.mass > 0.0 {
            let (xyz, rpy, i) = match b.shape {
                Some((shape, xyz, rpy)) => (xyz, rpy, shape.inertia(b.mass)),
                None => ([0.0; 3], [0.0; 3], [1e-6; 3]),
            };
            let _ = writeln!(out, "    <inertial>");
            let _ = writeln!(
                out,
                "      <origin xyz=\"{}\" rpy=\"{}\"/>",
                v3(xyz),
                v3(rpy)
            );
            let _ = writeln!(out, "      <mass value=\"{}\"/>", num(b.mass));
            let _ = writeln!(
                out,
                "      <inertia ixx=\"{}\" ixy=\"0\" ixz=\"0\" iyy=\"{}\" iyz=\"0\" izz=\"{}\"/>",
                num(i[0]),
                num(i[1]),
                num(i[2])
            );
            let _ = writeln!(out, "    </inertial>");
        }
        if let Some((shape, xyz, rpy)) = b.shape {
            let geometry = match shape {
                Shape::Box(s) => format!("<box size=\"{}\"/>", v3(s)),
                Shape::Cylinder(r, h) => {
                    format!("<cylinder radius=\"{}\" length=\"{}\"/>", num(r), num(h))
                }
            };
            for tag in ["visual", "collision"] {
                let _ = writeln!(out, "    <{tag}>");
                let _ = writeln!(
                    out,
                    "      <origin xyz=\"{}\" rpy=\"{}\"/>",
                    v3(xyz),
                    v3(rpy)
                );
                let _ = writeln!(out, "      <geometry>{geometry}</geometry>");
                let _ = writeln!(out, "    </{tag}>");
            }
        }
        let _ = writeln!(out, "  </link>");
    }
    for j in &joints {
        let _ = writeln!(out, "  <joint name=\"{}\" type=\"{}\">", j.name, j.kind);
        let _ = writeln!(out, "    <parent link=\"{}\"/>", j.parent);
        let _ = writeln!(out, "    <child link=\"{}\"/>", j.child);
        let _ = writeln!(out, "    <origin xyz=\"{}\" rpy=\"0 0 0\"/>", v3(j.xyz));
        if j.kind == "revolute" {
            let _ = writeln!(out, "    <axis xyz=\"{}\"/>", v3(j.axis));
            let master = j
                .mimic
                .as_ref()
                .map_or(j.name.as_str(), |(m, _)| m.as_str());
            let lim = slot_of(master)
                .and_then(|s| table.limits(s))
                .unwrap_or_else(|| panic!("no limits for {master}"));
            let _ = writeln!(
                out,
                "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
                num(lim.lower),
                num(lim.upper),
                num(lim.torque),
                num(lim.velocity)
            );
            if let Some((m, k)) = &j.mimic {
                let _ = writeln!(
                    out,
                    "    <mimic joint=\"{m}\" multiplier=\"{}\" offset=\"0\"/>",
                    num(*k)
                );
            }
        }
        let _ = writeln!(out, "  </joint>");
    }
    let _ = writeln!(out, "</robot>");
    out
}

fn num(x: f64) -> String {
    let s = format!("{:.9}", x + 0.0);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_owned() }
}

fn v3(v: [f64; 3]) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}
