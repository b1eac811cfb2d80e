//! Percentiles of measured samples.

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        let s = Summary::of(&mut v).unwrap();
        assert_eq!((s.min, s.p50, s.p99, s.p999, s.max), (1.0, 500.0, 990.0, 999.0, 1000.0));
        assert!(Summary::of(&mut []).is_none());
    }
}
