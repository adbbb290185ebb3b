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
/// samples are merged, so wiggles do not split a peak.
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
}
