//! Classification metrics: top-1 accuracy, mean class accuracy (mAcc: the mean of per-class
//! recall over the classes present in the split), per-class recall, confusion matrix.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub top1: f64,
    pub macc: f64,
    /// Recall per class; `null` for classes absent from the split.
    pub per_class: Vec<Option<f64>>,
    /// `confusion[true][predicted]` counts.
    pub confusion: Vec<Vec<u64>>,
    pub samples: usize,
}

impl Metrics {
    pub fn compute(targets: &[usize], predictions: &[usize], classes: usize) -> Self {
        let mut confusion = vec![vec![0u64; classes]; classes];
        for (&t, &p) in targets.iter().zip(predictions) {
            confusion[t][p] += 1;
        }
        let correct: u64 = (0..classes).map(|c| confusion[c][c]).sum();
        let per_class: Vec<Option<f64>> = confusion
            .iter()
            .enumerate()
            .map(|(c, row)| {
                let n: u64 = row.iter().sum();
                (n > 0).then(|| row[c] as f64 / n as f64)
            })
            .collect();
        let present: Vec<f64> = per_class.iter().flatten().copied().collect();
        Self {
            top1: if targets.is_empty() { 0.0 } else { correct as f64 / targets.len() as f64 },
            macc: if present.is_empty() { 0.0 } else { present.iter().sum::<f64>() / present.len() as f64 },
            per_class,
            confusion,
            samples: targets.len(),
        }
    }

    /// Whether `self` is a better validation result than `other`: higher mAcc, ties broken by
    /// higher top-1 (an exact tie keeps the earlier epoch).
    pub fn better_than(&self, other: &Metrics) -> bool {
        self.macc > other.macc || (self.macc == other.macc && self.top1 > other.top1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_case() {
        // Class 0: 3 of 4 right; class 1: 1 of 1; class 2: absent.
        let m = Metrics::compute(&[0, 0, 0, 0, 1], &[0, 0, 0, 1, 1], 3);
        assert!((m.top1 - 0.8).abs() < 1e-12);
        assert!((m.macc - (0.75 + 1.0) / 2.0).abs() < 1e-12);
        assert_eq!(m.per_class, vec![Some(0.75), Some(1.0), None]);
        assert_eq!(m.confusion[0], vec![3, 1, 0]);
        let worse = Metrics::compute(&[0, 1], &[1, 1], 3);
        assert!(m.better_than(&worse) && !worse.better_than(&m));
    }
}
