//! ZMP preview control (Kajita et al., ICRA 2003): the cart-table model — a point mass at height
//! `z` whose ZMP is `p = x − (z/g)·ẍ` — driven by its jerk, with the optimal gains of a
//! linear-quadratic servo that sees the ZMP reference a horizon ahead (Katayama et al. 1985). The
//! gains are solved once, when the controller is built (a Riccati iteration: not loop work);
//! each cycle's step is a dot product over the horizon, bounded and allocation-free.

use nalgebra::{Matrix1x3, Matrix3, Matrix4, RowVector4, Vector3, Vector4};

/// Most preview samples (2 s at hubod's 100 Hz; 4 s at 500 Hz is beyond it).
pub const MAX_HORIZON: usize = 400;

/// Why the gains cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PreviewError {
    /// A parameter outside its range.
    #[error("preview control: {field} = {value}: must be {range}")]
    Setting {
        /// Which.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        range: &'static str,
    },
    /// The Riccati iteration did not settle (should not happen for valid settings).
    #[error(
        "preview control: the Riccati equation did not converge for dt {dt} s, height {height} m"
    )]
    NoConvergence {
        /// Sample time, s.
        dt: f64,
        /// Model height, m.
        height: f64,
    },
}

/// The gains of one cart-table model.
#[derive(Debug, Clone)]
pub struct PreviewGains {
    dt: f64,
    height: f64,
    a: Matrix3<f64>,
    b: Vector3<f64>,
    c: Matrix1x3<f64>,
    /// Gain on the integral of the ZMP error.
    gi: f64,
    /// Gain on the state (position, velocity, acceleration).
    gx: Matrix1x3<f64>,
    /// Gains on the reference `j` samples ahead, j = 1..=horizon.
    gd: [f64; MAX_HORIZON],
    horizon: usize,
}

impl PreviewGains {
    /// Gains for sample time `dt` (s), model height `height` (m, the COM over the ZMP plane),
    /// `horizon` samples of preview, ZMP-error weight 1 and jerk weight `jerk_weight`.
    pub fn new(
        dt: f64,
        height: f64,
        horizon: usize,
        jerk_weight: f64,
    ) -> Result<Self, PreviewError> {
        let check = |field, value: f64, ok: bool, range| {
            if ok {
                Ok(())
            } else {
                Err(PreviewError::Setting {
                    field,
                    value,
                    range,
                })
            }
        };
        check(
            "dt",
            dt,
            dt.is_finite() && (1e-4..=0.1).contains(&dt),
            "0.0001-0.1 s",
        )?;
        check(
            "height",
            height,
            height.is_finite() && (0.1..=3.0).contains(&height),
            "0.1-3 m",
        )?;
        check(
            "horizon",
            horizon as f64,
            (1..=MAX_HORIZON).contains(&horizon),
            "1-400 samples",
        )?;
        check(
            "jerk_weight",
            jerk_weight,
            jerk_weight.is_finite() && jerk_weight > 0.0 && jerk_weight <= 1.0,
            "in (0, 1]",
        )?;
        let g = 9.81;
        #[rustfmt::skip]
        let a = Matrix3::new(
            1.0, dt, dt * dt / 2.0,
            0.0, 1.0, dt,
            0.0, 0.0, 1.0,
        );
        let b = Vector3::new(dt.powi(3) / 6.0, dt * dt / 2.0, dt);
        let c = Matrix1x3::new(1.0, 0.0, -height / g);
        // The servo's augmented system: [integral of the ZMP error; the state's increment].
        let mut aa = Matrix4::zeros();
        aa[(0, 0)] = 1.0;
        aa.fixed_view_mut::<1, 3>(0, 1).copy_from(&(c * a));
        aa.fixed_view_mut::<3, 3>(1, 1).copy_from(&a);
        let mut bb = Vector4::zeros();
        bb[0] = (c * b)[0];
        bb.fixed_rows_mut::<3>(1).copy_from(&b);
        let mut q = Matrix4::zeros();
        q[(0, 0)] = 1.0;
        let r = jerk_weight;
        // P = AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q, iterated to its fixed point.
        let mut p = q;
        let mut converged = false;
        for _ in 0..200_000 {
            let pb = p * bb;
            let s = r + (bb.transpose() * pb)[0];
            let next =
                aa.transpose() * p * aa - (aa.transpose() * pb) * (pb.transpose() * aa) / s + q;
            let change = (next - p).abs().max();
            p = next;
            if change <= 1e-10 * p.abs().max() {
                converged = true;
                break;
            }
        }
        if !converged || !p.iter().all(|v| v.is_finite()) {
            return Err(PreviewError::NoConvergence { dt, height });
        }
        let s = r + (bb.transpose() * p * bb)[0];
        let k: RowVector4<f64> = (bb.transpose() * p * aa) / s;
        let gi = k[0];
        let gx = Matrix1x3::new(k[1], k[2], k[3]);
        // Preview gains: G(1) = −Gi, G(j) = (R + BᵀPB)⁻¹ Bᵀ X(j−1), X(j) = Acᵀ X(j−1).
        let ac = aa - bb * k;
        let mut x = -(ac.transpose() * p * Vector4::new(1.0, 0.0, 0.0, 0.0));
        let mut gd = [0.0; MAX_HORIZON];
        gd[0] = -gi;
        for g in gd.iter_mut().take(horizon).skip(1) {
            *g = (bb.transpose() * x)[0] / s;
            x = ac.transpose() * x;
        }
        Ok(Self {
            dt,
            height,
            a,
            b,
            c,
            gi,
            gx,
            gd,
            horizon,
        })
    }

    /// Samples of preview.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Sample time, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Model height, s.
    pub fn height(&self) -> f64 {
        self.height
    }
}

/// One axis of the cart-table model under preview control.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreviewAxis {
    /// Position, velocity, acceleration of the mass.
    pub state: Vector3<f64>,
    /// Sum of the ZMP errors so far.
    error_sum: f64,
}

impl PreviewAxis {
    /// At rest at `position`.
    pub fn at(position: f64) -> Self {
        Self {
            state: Vector3::new(position, 0.0, 0.0),
            error_sum: 0.0,
        }
    }

    /// The model's ZMP now.
    pub fn zmp(&self, gains: &PreviewGains) -> f64 {
        (gains.c * self.state)[0]
    }

    /// One sample: `reference(j)` is the ZMP reference `j` samples from now (j = 0 is now,
    /// `1..=horizon` ahead). Returns the new position.
    pub fn step(&mut self, gains: &PreviewGains, reference: impl Fn(usize) -> f64) -> f64 {
        self.error_sum += self.zmp(gains) - reference(0);
        let mut u = -gains.gi * self.error_sum - (gains.gx * self.state)[0];
        for j in 1..=gains.horizon {
            u -= gains.gd[j - 1] * reference(j);
        }
        self.state = gains.a * self.state + gains.b * u;
        self.state[0]
    }

    /// Moves the mass by `offset` (a re-anchoring of the frame: velocity and the error sum kept).
    pub fn shift(&mut self, offset: f64) {
        self.state[0] += offset;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_zmp_follows_a_step_of_its_reference_and_the_mass_moves_before_it() {
        let gains = PreviewGains::new(0.01, 0.8, 160, 1e-6).unwrap();
        let mut axis = PreviewAxis::at(0.0);
        // The reference steps from 0 to 0.1 m at sample 300.
        let at = |k: usize| if k >= 300 { 0.1 } else { 0.0 };
        let mut moved_early = false;
        let mut worst_late = 0.0_f64;
        for k in 0..800 {
            let x = axis.step(&gains, |j| at(k + j));
            if k < 300 && x > 0.005 {
                moved_early = true;
            }
            if k > 450 {
                worst_late = worst_late.max((axis.zmp(&gains) - 0.1).abs());
            }
        }
        assert!(moved_early, "the mass saw the step coming");
        assert!(worst_late < 1e-3, "ZMP error after settling {worst_late}");
        assert!((axis.state[0] - 0.1).abs() < 1e-3, "{:?}", axis.state);
    }

    #[test]
    fn bad_settings_name_the_field() {
        let e = PreviewGains::new(0.01, f64::NAN, 160, 1e-6).unwrap_err();
        assert_eq!(
            e.to_string(),
            "preview control: height = NaN: must be 0.1-3 m"
        );
        assert!(PreviewGains::new(0.01, 0.8, 0, 1e-6).is_err());
        assert!(PreviewGains::new(0.01, 0.8, 160, 0.0).is_err());
    }
}
