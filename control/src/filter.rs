//! First-order low-pass filters, set by cut-off frequency. Written here rather than taken from a
//! DSP crate: one line of arithmetic, and the loop must own its state (no allocation, no locks).

/// A first-order low-pass filter: `y += a·(x − y)`, with `a = 1 − exp(−2π·fc·dt)` (the exact
/// discretisation of `τ·ẏ = x − y`, τ = 1/(2π·fc)). Starts at the first sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass<const N: usize> {
    cutoff_hz: f64,
    value: [f64; N],
    started: bool,
}

impl<const N: usize> LowPass<N> {
    /// A filter with cut-off `cutoff_hz`; `f64::INFINITY` passes every sample unchanged.
    pub fn new(cutoff_hz: f64) -> Self {
        Self {
            cutoff_hz,
            value: [0.0; N],
            started: false,
        }
    }

    /// Filters `x`, sampled `dt` s after the previous sample; the new output.
    pub fn update(&mut self, x: &[f64; N], dt: f64) -> &[f64; N] {
        let a = if self.started {
            1.0 - (-std::f64::consts::TAU * self.cutoff_hz * dt).exp()
        } else {
            1.0
        };
        for (y, x) in self.value.iter_mut().zip(x) {
            // A non-finite sample would stay in the state for ever: it is skipped.
            if x.is_finite() {
                *y += a * (x - *y);
            }
        }
        self.started = true;
        &self.value
    }

    /// The latest output.
    pub fn value(&self) -> &[f64; N] {
        &self.value
    }

    /// Forgets the past: the next sample is taken as it is.
    pub fn reset(&mut self) {
        self.started = false;
    }
}

/// The steady-state gain of a sampled system at `freq_hz`: `system` is fed a unit sine sampled
/// every `dt` s; after `settle_s` the output over the next 50 periods is fitted (least squares)
/// by a sine, a cosine and a constant, and the amplitude at `freq_hz` returned. For the
/// frequency-response tests of this crate's filters.
#[cfg(test)]
pub(crate) fn gain_at(
    freq_hz: f64,
    dt: f64,
    settle_s: f64,
    mut system: impl FnMut(f64) -> f64,
) -> f64 {
    use nalgebra::{Matrix3, Vector3};
    let w = std::f64::consts::TAU * freq_hz;
    let settle = (settle_s / dt).ceil() as usize;
    let n = ((50.0 / freq_hz) / dt).round() as usize;
    let (mut normal, mut rhs) = (Matrix3::zeros(), Vector3::zeros());
    for k in 0..settle + n {
        let t = k as f64 * dt;
        let y = system((w * t).sin());
        if k >= settle {
            let (sn, cs) = (w * t).sin_cos();
            let basis = Vector3::new(sn, cs, 1.0);
            normal += basis * basis.transpose();
            rhs += basis * y;
        }
    }
    let fit = normal
        .lu()
        .solve(&rhs)
        .expect("the fit's normal equations are regular");
    fit.x.hypot(fit.y)
}

/// The gain of [`LowPass`] at `freq_hz`, exactly: y += a·(x − y) is a/(1 − (1−a)·z⁻¹).
#[cfg(test)]
pub(crate) fn low_pass_gain(cutoff_hz: f64, freq_hz: f64, dt: f64) -> f64 {
    let a = 1.0 - (-std::f64::consts::TAU * cutoff_hz * dt).exp();
    let wt = std::f64::consts::TAU * freq_hz * dt;
    let (re, im) = (1.0 - (1.0 - a) * wt.cos(), (1.0 - a) * wt.sin());
    a / re.hypot(im)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gain_at_the_cut_off_is_minus_3_db_and_as_the_discrete_filter_predicts() {
        // hubod's 100 Hz and Hubo-ACH's 200 Hz loops; the cut-offs of the shipped settings.
        for dt in [0.01, 0.005] {
            for fc in [1.0, 5.0, 15.0, 20.0] {
                let mut f = LowPass::<1>::new(fc);
                let g = gain_at(fc, dt, 2.0, |x| f.update(&[x], dt)[0]);
                let want = low_pass_gain(fc, fc, dt);
                assert!((g - want).abs() < 1e-3, "{fc} Hz at {dt} s: {g} vs {want}");
                // −3 dB where the cut-off is well below the sampling rate; above it the sampled
                // filter passes a little more (20 Hz at 100 Hz: 0.75).
                let tolerance = if fc * dt <= 0.05 { 0.02 } else { 0.05 };
                assert!(
                    (g - std::f64::consts::FRAC_1_SQRT_2).abs() < tolerance,
                    "{fc} Hz at {dt} s: gain {g:.3}"
                );
                // And it is a low-pass: a decade above, a tenth or less (well below Nyquist).
                if fc * 10.0 < 0.25 / dt {
                    let mut f = LowPass::<1>::new(fc);
                    let high = gain_at(10.0 * fc, dt, 2.0, |x| f.update(&[x], dt)[0]);
                    assert!(high < 0.12, "{fc} Hz: {high} a decade above");
                }
            }
        }
    }

    #[test]
    fn a_step_reaches_63_percent_after_one_time_constant() {
        let fc = 5.0;
        let dt = 0.001;
        let mut f = LowPass::<1>::new(fc);
        f.update(&[0.0], dt);
        let tau = 1.0 / (std::f64::consts::TAU * fc);
        let steps = (tau / dt).round() as usize;
        for _ in 0..steps {
            f.update(&[1.0], dt);
        }
        let y = f.value()[0];
        let want = 1.0 - (-(steps as f64) * dt / tau).exp();
        assert!((y - want).abs() < 1e-12, "{y} vs {want}");
        assert!((y - 0.632).abs() < 0.01);
    }

    #[test]
    fn the_first_sample_is_taken_as_it_is_and_nan_is_skipped() {
        let mut f = LowPass::<2>::new(1.0);
        assert_eq!(f.update(&[3.0, -1.0], 0.01), &[3.0, -1.0]);
        let y = *f.update(&[f64::NAN, -1.0], 0.01);
        assert_eq!(y, [3.0, -1.0]);
        let mut pass = LowPass::<1>::new(f64::INFINITY);
        pass.update(&[0.0], 0.01);
        assert_eq!(pass.update(&[2.0], 0.01), &[2.0]);
    }
}
