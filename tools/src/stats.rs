//! Percentiles of measured samples: of a kept set ([`Summary::of`]), or of a stream too long to
//! keep ([`Stream`]).

/// Summary of a set of samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Number of samples.
    pub n: usize,
    /// Smallest.
    pub min: f64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl Summary {
    /// Summarises `samples` (sorted in place); `None` if empty. Percentiles are nearest-rank.
    pub fn of(samples: &mut [f64]) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        samples.sort_by(f64::total_cmp);
        let n = samples.len();
        let rank = |p: f64| samples[((p * n as f64).ceil() as usize).clamp(1, n) - 1];
        Some(Self {
            n,
            min: samples[0],
            p50: rank(0.5),
            p99: rank(0.99),
            p999: rank(0.999),
            max: samples[n - 1],
            mean: samples.iter().sum::<f64>() / n as f64,
        })
    }

    /// As a JSON object.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({"n": self.n, "min": self.min, "p50": self.p50, "p99": self.p99,
            "p99_9": self.p999, "max": self.max, "mean": self.mean})
    }
}

/// A summary of a stream of durations that keeps no samples, so that a run of any length uses the
/// same memory: n, min, max, mean and standard deviation exact; percentiles from an HdrHistogram
/// to 3 significant digits (within 0.1 %).
#[derive(Debug, Clone)]
pub struct Stream {
    hist: hdrhistogram::Histogram<u64>,
    n: u64,
    min_ns: u64,
    max_ns: u64,
    // Welford's running mean and sum of squared deviations, ns.
    mean_ns: f64,
    m2: f64,
}

impl Default for Stream {
    fn default() -> Self {
        Self::new()
    }
}

impl Stream {
    /// Longest duration told apart, ns (an hour); longer ones count as an hour in the percentiles.
    const HIGHEST_NS: u64 = 3_600_000_000_000;

    /// Empty.
    pub fn new() -> Self {
        let hist = hdrhistogram::Histogram::new_with_bounds(1, Self::HIGHEST_NS, 3)
            .expect("valid HdrHistogram bounds");
        Self {
            hist,
            n: 0,
            min_ns: u64::MAX,
            max_ns: 0,
            mean_ns: 0.0,
            m2: 0.0,
        }
    }

    /// Adds a duration, ns.
    pub fn add_ns(&mut self, ns: u64) {
        self.hist.saturating_record(ns);
        self.n += 1;
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
        let delta = ns as f64 - self.mean_ns;
        self.mean_ns += delta / self.n as f64;
        self.m2 += delta * (ns as f64 - self.mean_ns);
    }

    /// How many were added.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// Whether none were added.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The (population) standard deviation, µs; NaN when empty.
    pub fn std_dev_us(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.m2 / self.n as f64).sqrt() * 1e-3
        }
    }

    /// The summary in µs; `None` if empty. Percentiles are nearest-rank, to 3 significant digits,
    /// and never outside [min, max].
    pub fn summary_us(&self) -> Option<Summary> {
        if self.n == 0 {
            return None;
        }
        let us = |ns: u64| ns as f64 * 1e-3;
        let rank = |p: f64| {
            us(self
                .hist
                .value_at_quantile(p)
                .clamp(self.min_ns, self.max_ns))
        };
        Some(Summary {
            n: self.n as usize,
            min: us(self.min_ns),
            p50: rank(0.5),
            p99: rank(0.99),
            p999: rank(0.999),
            max: us(self.max_ns),
            mean: self.mean_ns * 1e-3,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_agrees_with_the_kept_samples() {
        // Latency-like values: mostly 50-150 µs, a few long outliers.
        let mut stream = Stream::new();
        let mut kept = Vec::new();
        let mut x = 12345u64;
        for i in 0..100_000u64 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let ns = 50_000 + (x >> 33) % 100_000 + if i % 1000 == 0 { 5_000_000 } else { 0 };
            stream.add_ns(ns);
            kept.push(ns as f64 * 1e-3);
        }
        let s = stream.summary_us().unwrap();
        let exact = Summary::of(&mut kept).unwrap();
        assert_eq!((s.n, s.min, s.max), (exact.n, exact.min, exact.max));
        assert!(
            (s.mean - exact.mean).abs() < 1e-6 * exact.mean,
            "{} vs {}",
            s.mean,
            exact.mean
        );
        for (a, b) in [(s.p50, exact.p50), (s.p99, exact.p99), (s.p999, exact.p999)] {
            assert!((a - b).abs() <= 1e-3 * b, "{a} vs {b}");
        }
        let mean = kept.iter().sum::<f64>() / kept.len() as f64;
        let sd = (kept.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / kept.len() as f64).sqrt();
        assert!((stream.std_dev_us() - sd).abs() < 1e-6 * sd);
        assert!(Stream::new().summary_us().is_none() && Stream::new().std_dev_us().is_nan());
    }

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        let s = Summary::of(&mut v).unwrap();
        assert_eq!(
            (s.min, s.p50, s.p99, s.p999, s.max),
            (1.0, 500.0, 990.0, 999.0, 1000.0)
        );
        assert!(Summary::of(&mut []).is_none());
    }
}
