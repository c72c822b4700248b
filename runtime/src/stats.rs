//! Latency and lateness distributions, reported as the percentiles control engineers ask for.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// Percentiles in nanoseconds.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct Percentiles {
    pub count: u64,
    pub min_ns: u64,
    pub p50_ns: u64,
    pub p90_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    /// One in ten thousand is later: at 1 kHz, one tick in ten seconds — the tail a real-time
    /// user decides by. (Absent from reports written before it was kept.)
    #[serde(default)]
    pub p9999_ns: u64,
    pub max_ns: u64,
}

impl Percentiles {
    /// `p50 … µs  p99 … µs  p99.9 … µs  p99.99 … µs  max … µs`, as summaries print them.
    pub fn spread_us(&self) -> String {
        let us = |ns: u64| ns as f64 * 1e-3;
        format!(
            "p50 {:>7.1} µs  p99 {:>7.1} µs  p99.9 {:>7.1} µs  p99.99 {:>7.1} µs  max {:>8.1} µs",
            us(self.p50_ns),
            us(self.p99_ns),
            us(self.p999_ns),
            us(self.p9999_ns),
            us(self.max_ns)
        )
    }
}

/// Records durations from 1 ns to 100 s at three significant digits; nothing in `record`
/// allocates, so it is safe in the hot loop.
pub struct Distribution {
    histogram: Histogram<u64>,
}

impl Default for Distribution {
    fn default() -> Self {
        Distribution {
            histogram: Histogram::new_with_bounds(1, 100_000_000_000, 3)
                .expect("static histogram bounds are valid"),
        }
    }
}

impl Distribution {
    pub fn record(&mut self, ns: u64) {
        self.histogram.saturating_record(ns.max(1));
    }

    /// How many recorded values lie in `[low_ns, high_ns)`, for histograms.
    pub fn count_between(&self, low_ns: u64, high_ns: u64) -> u64 {
        if high_ns <= low_ns {
            return 0;
        }
        let h = &self.histogram;
        let below = |v: u64| -> u64 {
            h.iter_recorded()
                .take_while(|x| x.value_iterated_to() < v)
                .map(|x| x.count_at_value())
                .sum()
        };
        below(high_ns).saturating_sub(below(low_ns))
    }

    pub fn percentiles(&self) -> Percentiles {
        let h = &self.histogram;
        if h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            count: h.len(),
            min_ns: h.min(),
            p50_ns: h.value_at_quantile(0.50),
            p90_ns: h.value_at_quantile(0.90),
            p99_ns: h.value_at_quantile(0.99),
            p999_ns: h.value_at_quantile(0.999),
            p9999_ns: h.value_at_quantile(0.9999),
            max_ns: h.max(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_set() {
        let mut d = Distribution::default();
        for ns in 1..=1000 {
            d.record(ns * 1000);
        }
        let p = d.percentiles();
        assert_eq!(p.count, 1000);
        assert_eq!(p.min_ns, 1000);
        assert!((p.p50_ns as i64 - 500_000).abs() < 1000, "{p:?}");
        assert!((p.p99_ns as i64 - 990_000).abs() < 1000, "{p:?}");
        assert!(p.max_ns >= 999_000, "{p:?}");
        let between = d.count_between(100_000, 200_000);
        assert!((99..=101).contains(&between), "{between}");
        assert_eq!(d.count_between(0, u64::MAX), 1000);
        // Of 10 000 values, the 9 999th: all but the largest lie at or below it.
        let mut d = Distribution::default();
        for ns in 1..=10_000 {
            d.record(ns * 1000);
        }
        let p = d.percentiles();
        assert!((p.p9999_ns as i64 - 9_999_000).abs() <= 10_000, "{p:?}");
        assert!(p.p999_ns <= p.p9999_ns && p.p9999_ns <= p.max_ns, "{p:?}");
    }
}
