//! Strain windows over many time origins with bounded memory: a multiple-tau
//! ladder of snapshots. Level 0 keeps the last `m` frames; level l keeps `m`
//! snapshots taken every 2^l frames, so lags up to `m 2^L` frames are
//! covered with `(L + 1) m` snapshots instead of `m 2^L`, and every lag is
//! still averaged over all the time origins its level sees.

use std::collections::VecDeque;

pub struct MultiTau {
    m: usize,
    levels: Vec<VecDeque<(u64, Vec<f64>)>>,
    frame: u64,
}

impl MultiTau {
    /// Lags from 1 to at least `max_lag` frames, `m` (even) lags per level.
    pub fn new(m: usize, max_lag: u64) -> Self {
        let m = m.max(2) & !1;
        let mut levels = 1;
        while (m as u64) << (levels - 1) < max_lag {
            levels += 1;
        }
        Self {
            m,
            levels: vec![VecDeque::new(); levels],
            frame: 0,
        }
    }

    /// Whether level `l` is responsible for lag `lag` (each lag belongs to one level).
    fn owns(&self, l: usize, lag: u64) -> bool {
        let step = 1u64 << l;
        if !lag.is_multiple_of(step) {
            return false;
        }
        let j = lag / step;
        if l == 0 {
            j >= 1 && j <= self.m as u64
        } else {
            j > (self.m / 2) as u64 && j <= self.m as u64
        }
    }

    /// Adds the next frame's column; `visit(lag, then, now)` is called for
    /// every (origin, lag) pair that ends at this frame.
    pub fn push(&mut self, now: &[f64], mut visit: impl FnMut(u64, &[f64], &[f64])) {
        let t = self.frame;
        for l in 0..self.levels.len() {
            if !t.is_multiple_of(1u64 << l) {
                continue;
            }
            for (origin, then) in &self.levels[l] {
                let lag = t - origin;
                if self.owns(l, lag) {
                    visit(lag, then, now);
                }
            }
            let level = &mut self.levels[l];
            let reuse = if level.len() >= self.m {
                level.pop_front().map(|(_, v)| v)
            } else {
                None
            };
            let mut v = reuse.unwrap_or_default();
            v.clear();
            v.extend_from_slice(now);
            level.push_back((t, v));
        }
        self.frame += 1;
    }

    /// Every lag this ladder measures, in frames, rising.
    pub fn lags(&self) -> Vec<u64> {
        let mut lags: Vec<u64> = (0..self.levels.len())
            .flat_map(|l| (1..=self.m as u64).map(move |j| j << l))
            .filter(|&lag| (0..self.levels.len()).any(|l| self.owns(l, lag)))
            .collect();
        lags.sort_unstable();
        lags.dedup();
        lags
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_lag_is_visited_once_per_origin_its_level_keeps() {
        let mut mt = MultiTau::new(8, 100);
        let mut seen = std::collections::BTreeMap::<u64, u64>::new();
        for t in 0..1000u64 {
            mt.push(&[t as f64], |lag, then, now| {
                // The snapshot really is `lag` frames old.
                assert_eq!(now[0] - then[0], lag as f64);
                *seen.entry(lag).or_default() += 1;
            });
        }
        let lags: Vec<u64> = seen.keys().copied().collect();
        assert_eq!(lags, mt.lags());
        assert!(*lags.last().unwrap() >= 100);
        // Lag 1: every frame is an origin; lag 64 (level 3): every 8th frame.
        assert_eq!(seen[&1], 999);
        assert!(
            (seen[&64] as i64 - (1000 - 64) / 8).abs() <= 1,
            "{}",
            seen[&64]
        );
    }
}
