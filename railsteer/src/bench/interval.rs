//! The stack's latency against the bare chain's, round by round, with a
//! bootstrap interval: one noisy round must not decide the ratio.
//!
//! Each round measures the stack and the bare chain within seconds of each
//! other (in a shuffled order), so a round is a pair. The ratio at a
//! percentile is that of the histograms of all rounds merged; its interval
//! comes from resampling the rounds, pairs kept together, with
//! replacement: each resample merges its rounds' histograms again (as
//! compact value-count lists) and takes the ratio of the same percentile.
//! The interval is the resamples' central `confidence` range (the
//! percentile bootstrap).

use hdrhistogram::Histogram;
use rand::RngExt as _;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A ratio with its interval and what each round alone gave.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RatioInterval {
    /// The ratio of the merged histograms' percentiles.
    pub ratio: f64,
    /// The interval's lower bound.
    pub low: f64,
    /// The interval's upper bound: what the overhead check judges.
    pub high: f64,
    /// Each round's own ratio, in the order the rounds ran.
    pub per_round: Vec<f64>,
}

/// One round's histogram as (highest equivalent value, count) pairs, in
/// increasing value: the values hdrhistogram's quantiles return.
fn compact(h: &Histogram<u64>) -> Vec<(u64, u64)> {
    h.iter_recorded()
        .map(|v| (v.value_iterated_to(), v.count_at_value()))
        .collect()
}

/// The value at quantile `q` of the merge of `parts` (1.0: the largest),
/// µs; `scratch` is reused between calls.
fn quantile_of(parts: &[&[(u64, u64)]], q: f64, scratch: &mut Vec<(u64, u64)>) -> f64 {
    scratch.clear();
    for p in parts {
        scratch.extend_from_slice(p);
    }
    scratch.sort_unstable_by_key(|&(v, _)| v);
    let total: u64 = scratch.iter().map(|&(_, c)| c).sum();
    if total == 0 {
        return 0.0;
    }
    // As hdrhistogram: the first value whose cumulative count reaches
    // q times the total (at least one sample).
    let want = ((q.clamp(0.0, 1.0) * total as f64).ceil() as u64).max(1);
    let mut seen = 0;
    for &(v, c) in scratch.iter() {
        seen += c;
        if seen >= want {
            return v as f64 * 1e-3;
        }
    }
    scratch.last().map_or(0.0, |&(v, _)| v as f64 * 1e-3)
}

/// The ratio `stack / raw` at each quantile of `quantiles`, over paired
/// rounds (`stack[i]` and `raw[i]` measured in round `i`), with a
/// `confidence` interval from `resamples` bootstrap resamples drawn with
/// `seed`. `ratio` is `merged(stack) / merged(raw)` from `at`, the
/// summary's own percentile function, so it equals the merged ratio the
/// summary reports.
pub fn ratio_intervals(
    stack: &[Histogram<u64>],
    raw: &[Histogram<u64>],
    quantiles: &[f64],
    (resamples, confidence, seed): (usize, f64, u64),
    at: impl Fn(&Histogram<u64>, f64) -> f64,
) -> Vec<RatioInterval> {
    assert_eq!(stack.len(), raw.len(), "rounds come in pairs");
    let n = stack.len();
    let (cs, cr): (Vec<_>, Vec<_>) = (
        stack.iter().map(compact).collect(),
        raw.iter().map(compact).collect(),
    );
    let mut merged_s = rt_core::exec::timing::empty();
    let mut merged_r = rt_core::exec::timing::empty();
    for (s, r) in stack.iter().zip(raw) {
        // Same bounds and precision as every timing histogram.
        let _ = merged_s.add(s);
        let _ = merged_r.add(r);
    }
    let ratio = |s: f64, r: f64| s / r.max(1e-3);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut scratch = Vec::new();
    // samples[k][b]: quantile k's ratio in resample b.
    let mut samples: Vec<Vec<f64>> = vec![Vec::with_capacity(resamples); quantiles.len()];
    let mut pick_s: Vec<&[(u64, u64)]> = Vec::with_capacity(n);
    let mut pick_r: Vec<&[(u64, u64)]> = Vec::with_capacity(n);
    for _ in 0..resamples {
        pick_s.clear();
        pick_r.clear();
        for _ in 0..n {
            let i = rng.random_range(0..n);
            pick_s.push(&cs[i]);
            pick_r.push(&cr[i]);
        }
        for (k, &q) in quantiles.iter().enumerate() {
            let s = quantile_of(&pick_s, q, &mut scratch);
            let r = quantile_of(&pick_r, q, &mut scratch);
            samples[k].push(ratio(s, r));
        }
    }
    let tail = (1.0 - confidence.clamp(0.0, 1.0)) / 2.0;
    quantiles
        .iter()
        .zip(samples)
        .map(|(&q, mut b)| {
            b.sort_by(f64::total_cmp);
            let pick = |p: f64| {
                if b.is_empty() {
                    f64::NAN
                } else {
                    b[((p * (b.len() - 1) as f64).round() as usize).min(b.len() - 1)]
                }
            };
            RatioInterval {
                ratio: ratio(at(&merged_s, q), at(&merged_r, q)),
                low: pick(tail),
                high: pick(1.0 - tail),
                per_round: cs
                    .iter()
                    .zip(&cr)
                    .map(|(s, r)| {
                        ratio(
                            quantile_of(&[s], q, &mut scratch),
                            quantile_of(&[r], q, &mut scratch),
                        )
                    })
                    .collect(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hist(values_us: impl IntoIterator<Item = u64>) -> Histogram<u64> {
        let mut h = rt_core::exec::timing::empty();
        for v in values_us {
            h.record(v * 1000).unwrap();
        }
        h
    }

    fn at(h: &Histogram<u64>, q: f64) -> f64 {
        h.value_at_quantile(q) as f64 * 1e-3
    }

    #[test]
    fn the_compact_quantile_is_hdrhistograms() {
        let h = hist((1..=1000).map(|k| 50 + (k * 37) % 400));
        let c = compact(&h);
        let mut s = Vec::new();
        for q in [0.01, 0.5, 0.9, 0.99, 0.999] {
            assert_eq!(quantile_of(&[&c], q, &mut s), at(&h, q), "q {q}");
        }
    }

    /// Rounds whose stack is 1.2 times their chain whatever the round's
    /// noise give 1.2 with a narrow interval; one stack round twice as
    /// slow widens the interval upwards and moves its own round's ratio,
    /// not the others'.
    #[test]
    fn a_steady_ratio_is_tight_and_one_bad_round_widens_it_upwards() {
        let rounds = 12;
        let base = |r: u64| (0..2000u64).map(move |k| 100 + r * 13 + (k * 7919) % 200);
        let raw: Vec<_> = (0..rounds).map(|r| hist(base(r))).collect();
        let stack: Vec<_> = (0..rounds)
            .map(|r| hist(base(r).map(|v| v * 6 / 5)))
            .collect();
        let q = [0.5, 0.99];
        let iv = ratio_intervals(&stack, &raw, &q, (500, 0.95, 7), at);
        for i in &iv {
            assert!((i.ratio - 1.2).abs() < 0.02, "{i:?}");
            assert!(i.low <= i.ratio && i.ratio <= i.high, "{i:?}");
            assert!(i.high - i.low < 0.03, "{i:?}");
            assert_eq!(i.per_round.len(), rounds as usize);
        }
        let mut slow = stack.clone();
        slow[3] = hist(base(3).map(|v| v * 12 / 5));
        let wide = ratio_intervals(&slow, &raw, &q, (500, 0.95, 7), at);
        assert!(
            wide[1].high > iv[1].high + 0.05,
            "{:?} vs {:?}",
            wide[1],
            iv[1]
        );
        assert!((wide[1].per_round[3] - 2.4).abs() < 0.05, "{:?}", wide[1]);
        assert!((wide[1].per_round[4] - 1.2).abs() < 0.02, "{:?}", wide[1]);
        // The same seed, the same interval.
        assert_eq!(ratio_intervals(&slow, &raw, &q, (500, 0.95, 7), at), wide);
    }
}
