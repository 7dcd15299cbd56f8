//! The temporal filters of MediaPipe's landmark smoothing, as its `LowPassFilter` (single
//! precision) and `OneEuroFilter` (double precision, the values kept by single-precision
//! low-pass filters) compute them, so that smoothed landmarks follow MediaPipe's to rounding.

/// An exponential moving average: the first value passes, then `alpha v + (1 - alpha) last`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LowPass {
    alpha: f32,
    /// The last input, and the last output, once a value has passed.
    last: Option<(f32, f32)>,
}

impl LowPass {
    pub fn new(alpha: f32) -> Self {
        Self { alpha: alpha.clamp(0.0, 1.0), last: None }
    }

    pub fn apply(&mut self, v: f32) -> f32 {
        self.apply_with(v, self.alpha)
    }

    /// [`Self::apply`] with `alpha` (clamped to [0, 1]) from now on.
    pub fn apply_with(&mut self, v: f32, alpha: f32) -> f32 {
        self.alpha = alpha.clamp(0.0, 1.0);
        let out = match self.last {
            Some((_, stored)) => self.alpha * v + (1.0 - self.alpha) * stored,
            None => v,
        };
        self.last = Some((v, out));
        out
    }

    /// The last input, once there was one.
    pub fn last_raw(&self) -> Option<f32> {
        self.last.map(|(raw, _)| raw)
    }
}

/// The settings of a one-euro filter (Casiez et al., 2012) in MediaPipe's terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneEuroSettings {
    /// The sampling rate assumed until two timestamps give one (MediaPipe's default, 30 Hz).
    pub frequency: f64,
    pub min_cutoff: f64,
    pub beta: f64,
    pub derivate_cutoff: f64,
}

/// A one-euro filter: a low-pass filter whose cutoff grows with the (smoothed) speed of the
/// value, so that slow motion is smoothed hard and fast motion follows with little lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneEuro {
    s: OneEuroSettings,
    frequency: f64,
    x: LowPass,
    dx: LowPass,
    /// The last timestamp, in nanoseconds (0 before the first value).
    last_ns: i64,
}

impl OneEuro {
    pub fn new(s: OneEuroSettings) -> Self {
        let mut f = Self { s, frequency: s.frequency, x: LowPass::default(), dx: LowPass::default(), last_ns: 0 };
        f.x = LowPass::new(f.alpha(s.min_cutoff) as f32);
        f.dx = LowPass::new(f.alpha(s.derivate_cutoff) as f32);
        f
    }

    fn alpha(&self, cutoff: f64) -> f64 {
        let te = 1.0 / self.frequency;
        let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff);
        1.0 / (1.0 + tau / te)
    }

    /// The filtered `value` at `ns` nanoseconds; `value_scale` scales its speed (the inverse of
    /// the object's size, so that the same motion relative to the object is smoothed alike at
    /// any distance). A timestamp not after the last returns `value` unfiltered.
    pub fn apply(&mut self, ns: i64, value_scale: f64, value: f64) -> f64 {
        if self.last_ns >= ns {
            return value;
        }
        if self.last_ns != 0 && ns != 0 {
            self.frequency = 1.0 / ((ns - self.last_ns) as f64 * 1e-9);
        }
        self.last_ns = ns;
        let dvalue = match self.x.last_raw() {
            Some(last) => (value - last as f64) * value_scale * self.frequency,
            None => 0.0,
        };
        let edvalue = self.dx.apply_with(dvalue as f32, self.alpha(self.s.derivate_cutoff) as f32) as f64;
        let cutoff = self.s.min_cutoff + self.s.beta * edvalue.abs();
        self.x.apply_with(value as f32, self.alpha(cutoff) as f32) as f64
    }
}

/// A one-euro filter per coordinate of every landmark, and a low-pass filter of each
/// landmark's visibility (MediaPipe's `VisibilitySmoothingCalculator`, alpha 0.1, before its
/// `LandmarksSmoothingCalculator`). Empty until the first landmarks.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkSmoother {
    settings: OneEuroSettings,
    /// Whether the speed is scaled by the object's size (off for world landmarks in metres).
    value_scaling: bool,
    filters: Vec<[OneEuro; 3]>,
    visibility: Vec<LowPass>,
}

/// Objects smaller than this (MediaPipe's `min_allowed_object_scale`) pass unfiltered.
const MIN_OBJECT_SCALE: f32 = 1e-6;

impl LandmarkSmoother {
    pub fn new(settings: OneEuroSettings, value_scaling: bool) -> Self {
        Self { settings, value_scaling, filters: Vec::new(), visibility: Vec::new() }
    }

    /// Forgets the coordinates (not the visibilities): what MediaPipe's graph does where a
    /// frame has no landmarks and the smoothing calculator is still run (for its image size).
    pub fn reset_coordinates(&mut self) {
        self.filters.clear();
    }

    /// Smooths the visibility of `vis` (where given: one per landmark) and then the coordinates of
    /// `points` in place, at `ns` nanoseconds, for an object `object_scale` across (the unit of
    /// the points).
    pub fn apply(&mut self, ns: i64, object_scale: f32, points: &mut [[f32; 3]], vis: Option<&mut [f32]>) {
        if let Some(vis) = vis {
            if self.visibility.is_empty() {
                self.visibility = vec![LowPass::new(0.1); vis.len()];
            }
            for (v, f) in vis.iter_mut().zip(&mut self.visibility) {
                *v = f.apply(*v);
            }
        }
        if self.filters.is_empty() {
            self.filters = vec![[OneEuro::new(self.settings); 3]; points.len()];
        }
        let mut value_scale = 1.0f32;
        if self.value_scaling {
            if object_scale < MIN_OBJECT_SCALE {
                return;
            }
            value_scale = 1.0 / object_scale;
        }
        for (p, f) in points.iter_mut().zip(&mut self.filters) {
            for k in 0..3 {
                p[k] = f[k].apply(ns, value_scale as f64, p[k] as f64) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_low_pass_filter_passes_the_first_value_then_averages() {
        let mut f = LowPass::new(0.1);
        assert_eq!(f.apply(10.0), 10.0);
        assert!((f.apply(20.0) - 11.0).abs() < 1e-6);
        assert_eq!(f.last_raw(), Some(20.0));
    }

    #[test]
    fn a_one_euro_filter_smooths_slow_changes_and_follows_fast_ones() {
        let s = OneEuroSettings { frequency: 30.0, min_cutoff: 0.05, beta: 80.0, derivate_cutoff: 1.0 };
        let step = 33_333_000;
        // The first value passes.
        let mut f = OneEuro::new(s);
        assert_eq!(f.apply(step, 1.0, 5.0), 5.0);
        // By hand: frequency 1 / 33.333 ms; dvalue = 1 * 30.0003; its filter's alpha at cutoff 1
        // is 1 / (1 + 30.0003 / (2 pi)); the value's cutoff 0.05 + 80 |edvalue|.
        let freq = 1.0 / 0.033333;
        let alpha = |c: f64| 1.0 / (1.0 + (1.0 / (2.0 * std::f64::consts::PI * c)) * freq);
        let ed = alpha(1.0) * freq;
        let want = 5.0 + alpha(0.05 + 80.0 * ed) * 1.0;
        let got = f.apply(2 * step, 1.0, 6.0);
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        // A repeated timestamp is passed through.
        assert_eq!(f.apply(2 * step, 1.0, 9.0), 9.0);
        // A tiny, slow change is smoothed away almost entirely; a large one mostly followed.
        let mut slow = OneEuro::new(s);
        slow.apply(step, 0.01, 100.0);
        assert!((slow.apply(2 * step, 0.01, 100.1) - 100.0).abs() < 0.05);
        let mut fast = OneEuro::new(s);
        fast.apply(step, 0.01, 100.0);
        assert!(fast.apply(2 * step, 0.01, 200.0) > 170.0);
    }
}
