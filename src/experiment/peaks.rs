//! Peaks of a probe velocity series, as PHYSICS.md defines them: the "1st" and "2nd" peaks
//! of a pulse are its first and second local extrema in time, alternating in sign,
//! ignoring wiggles below a noise threshold.

/// A local extremum of a sampled series.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Peak {
    /// Sample index.
    pub index: usize,
    pub time: f64,
    /// Signed value.
    pub value: f64,
}

/// Extrema of `v` within samples `range`, in time order, alternating in sign, each with
/// magnitude at least `threshold`.
///
/// A lobe is a maximal run of samples of one sign whose magnitude exceeds the threshold;
/// its extremum is its peak. Lobes of the same sign separated only by sub-threshold
/// samples are merged, so wiggles do not split a peak. A lobe still growing at the last
/// sample of the range has no peak yet (the pulse has not turned within it), so it gives
/// none rather than the range's edge.
pub fn extrema(times: &[f64], v: &[f64], range: std::ops::Range<usize>, threshold: f64) -> Vec<Peak> {
    let mut peaks: Vec<Peak> = Vec::new();
    let end = range.end.min(v.len());
    for i in range.start..end {
        let x = v[i];
        if x.abs() < threshold {
            continue;
        }
        match peaks.last_mut() {
            Some(last) if last.value.signum() == x.signum() => {
                if x.abs() > last.value.abs() {
                    *last = Peak { index: i, time: times[i], value: x };
                }
            }
            _ => peaks.push(Peak { index: i, time: times[i], value: x }),
        }
    }
    if peaks.last().is_some_and(|p| p.index + 1 == end) {
        peaks.pop();
    }
    peaks
}

/// The leading peak (first extremum above `threshold`) of `v`, if any.
pub fn leading_peak(times: &[f64], v: &[f64], threshold: f64) -> Option<Peak> {
    extrema(times, v, 0..v.len(), threshold).into_iter().next()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extrema_alternate_and_ignore_subthreshold_wiggles() {
        let t: Vec<f64> = (0..9).map(|i| i as f64).collect();
        let v = [0.0, 0.5, 1.0, 0.01, 0.9, -0.2, -0.7, -0.3, 0.001];
        let p = extrema(&t, &v, 0..9, 0.05);
        assert_eq!(p.len(), 2);
        assert_eq!((p[0].index, p[0].value), (2, 1.0));
        assert_eq!((p[1].index, p[1].value), (6, -0.7));
    }

    #[test]
    fn a_lobe_still_growing_at_the_end_of_the_range_has_no_peak_yet() {
        // A precursor still rising when the series ends (the pulse has not reached the
        // probe): its edge value is no peak.
        let t: Vec<f64> = (0..6).map(|i| i as f64).collect();
        let v = [0.0, 1.0, -0.5, -0.1, 0.2, 0.4];
        let p = extrema(&t, &v, 0..6, 0.05);
        assert_eq!(p.iter().map(|p| p.index).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(extrema(&t, &v, 0..5, 0.05).len(), 2, "cut at the rising sample 4");
        assert_eq!(extrema(&t, &v, 0..2, 0.05).len(), 0, "the first lobe is still rising at sample 1");
    }
}
