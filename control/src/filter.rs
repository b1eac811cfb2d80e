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

#[cfg(test)]
mod tests {
    use super::*;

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
