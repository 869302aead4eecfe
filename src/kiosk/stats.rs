//! Frame-loop statistics without allocation: per-stage latency histograms
//! with logarithmic bins (p50/p99 to within one bin, about 3%), counters,
//! and a frames-per-second meter.

/// Pipeline stages that are timed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Capture = 0,
    Skeleton,
    Transfer,
    Render,
    Transition,
    Composite,
    Display,
    Frame,
}

impl Stage {
    pub const COUNT: usize = 8;
    pub const ALL: [Stage; Stage::COUNT] = [
        Stage::Capture,
        Stage::Skeleton,
        Stage::Transfer,
        Stage::Render,
        Stage::Transition,
        Stage::Composite,
        Stage::Display,
        Stage::Frame,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Stage::Capture => "capture",
            Stage::Skeleton => "skeleton",
            Stage::Transfer => "transfer",
            Stage::Render => "render",
            Stage::Transition => "transition",
            Stage::Composite => "composite",
            Stage::Display => "display",
            Stage::Frame => "frame",
        }
    }
}

const BINS: usize = 256;
/// Smallest resolved latency: 1 microsecond; bins grow by 2^(1/16) (about 4.4%).
const MIN_MS: f64 = 0.001;
const BINS_PER_OCTAVE: f64 = 16.0;

/// A latency histogram in milliseconds.
#[derive(Clone, Debug)]
pub struct Histogram {
    bins: [u32; BINS],
    count: u64,
    sum_ms: f64,
    max_ms: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            bins: [0; BINS],
            count: 0,
            sum_ms: 0.0,
            max_ms: 0.0,
        }
    }
}

impl Histogram {
    fn bin(ms: f64) -> usize {
        if ms <= MIN_MS {
            return 0;
        }
        (((ms / MIN_MS).log2() * BINS_PER_OCTAVE) as usize + 1).min(BINS - 1)
    }

    fn bin_ms(i: usize) -> f64 {
        if i == 0 {
            MIN_MS
        } else {
            MIN_MS * 2f64.powf((i as f64 - 0.5) / BINS_PER_OCTAVE)
        }
    }

    pub fn record(&mut self, ms: f64) {
        let ms = if ms.is_finite() { ms.max(0.0) } else { 0.0 };
        self.bins[Self::bin(ms)] += 1;
        self.count += 1;
        self.sum_ms += ms;
        self.max_ms = self.max_ms.max(ms);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn mean_ms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum_ms / self.count as f64
        }
    }

    pub fn max_ms(&self) -> f64 {
        self.max_ms
    }

    /// The `q` quantile (0..=1), the centre of its bin; 0 when empty.
    pub fn quantile_ms(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let target = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut acc = 0u64;
        for (i, &b) in self.bins.iter().enumerate() {
            acc += b as u64;
            if acc >= target {
                return Self::bin_ms(i).min(self.max_ms);
            }
        }
        self.max_ms
    }

    pub fn clear(&mut self) {
        *self = Histogram::default();
    }
}

/// Everything the stats line reports.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    pub stages: [Histogram; Stage::COUNT],
    pub frames: u64,
    pub frames_with_shopper: u64,
    pub dropped_colour: u64,
    pub dropped_skeleton: u64,
    pub jumps: u64,
    pub transitions: u64,
    pub window_start_ms: f64,
}

impl Stats {
    pub fn record(&mut self, stage: Stage, ms: f64) {
        self.stages[stage as usize].record(ms);
    }

    pub fn stage(&self, stage: Stage) -> &Histogram {
        &self.stages[stage as usize]
    }

    /// Frames per second over the window ending at `now_ms`.
    pub fn fps(&self, now_ms: f64) -> f64 {
        let dt = (now_ms - self.window_start_ms) / 1000.0;
        if dt <= 0.0 {
            0.0
        } else {
            self.frames as f64 / dt
        }
    }

    /// Percentage of frames with an engaged shopper.
    pub fn shopper_percent(&self) -> f64 {
        if self.frames == 0 {
            0.0
        } else {
            100.0 * self.frames_with_shopper as f64 / self.frames as f64
        }
    }

    /// Starts a new window.
    pub fn reset(&mut self, now_ms: f64) {
        *self = Stats {
            window_start_ms: now_ms,
            ..Stats::default()
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_within_a_bin() {
        let mut h = Histogram::default();
        for i in 1..=1000 {
            h.record(i as f64 * 0.01); // 0.01 .. 10 ms uniform
        }
        let p50 = h.quantile_ms(0.5);
        let p99 = h.quantile_ms(0.99);
        assert!((p50 - 5.0).abs() / 5.0 < 0.05, "{p50}");
        assert!((p99 - 9.9).abs() / 9.9 < 0.05, "{p99}");
        assert_eq!(h.count(), 1000);
        assert!((h.mean_ms() - 5.005).abs() < 1e-6);
        h.record(f64::NAN);
        assert_eq!(h.count(), 1001);
    }
}
