//! Parameter spaces: the points of a product of axes, where groups of axes may be zipped
//! (vary together) instead of spanning a product.

/// Index tuples of the product of axes of lengths `lens` (the last axis fastest), with
/// each group of `zip` (axis numbers) advancing as one axis placed at its first member.
/// Errors say why, in terms of `names`.
pub fn product(
    lens: &[usize],
    names: &[&str],
    zip: &[Vec<String>],
    max: usize,
) -> Result<Vec<Vec<usize>>, (String, String)> {
    let n = lens.len();
    for (name, &len) in names.iter().zip(lens) {
        if len == 0 {
            return Err((name.to_string(), "the list is empty; give at least one value".into()));
        }
    }
    let mut group: Vec<usize> = (0..n).collect();
    for (g, members) in zip.iter().enumerate() {
        let mut len = None;
        for name in members {
            let Some(a) = names.iter().position(|x| x == name) else {
                return Err(("zip".into(), format!("{name:?} is not an axis; axes are {names:?}")));
            };
            if group[a] != a {
                return Err(("zip".into(), format!("axis {name:?} appears in two zip groups")));
            }
            group[a] = n + g;
            if *len.get_or_insert(lens[a]) != lens[a] {
                let all: Vec<usize> = members
                    .iter()
                    .filter_map(|m| names.iter().position(|x| x == m))
                    .map(|a| lens[a])
                    .collect();
                return Err((
                    "zip".into(),
                    format!("zipped axes {members:?} have different lengths {all:?}"),
                ));
            }
        }
    }
    let mut order: Vec<usize> = Vec::new();
    for &g in &group {
        if !order.contains(&g) {
            order.push(g);
        }
    }
    let size = |g: usize| lens[group.iter().position(|&x| x == g).expect("every group has an axis")];
    let total = order.iter().try_fold(1usize, |acc, &g| acc.checked_mul(size(g))).unwrap_or(usize::MAX);
    if total > max {
        return Err((
            "sweep".into(),
            format!("{total} points is more than {max}; split the sweep or zip axes together"),
        ));
    }
    let mut out = Vec::with_capacity(total);
    for mut k in 0..total {
        let mut index = vec![0usize; n];
        for &g in order.iter().rev() {
            let i = k % size(g);
            k /= size(g);
            for a in 0..n {
                if group[a] == g {
                    index[a] = i;
                }
            }
        }
        out.push(index);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zipped_axes_advance_together_and_the_rest_spans_a_product() {
        let names = ["a", "b", "c"];
        let full = product(&[2, 3, 2], &names, &[], 100).unwrap();
        assert_eq!(full.len(), 12);
        assert_eq!(full[1], vec![0, 0, 1]);
        let zipped = product(&[2, 3, 2], &names, &[vec!["a".into(), "c".into()]], 100).unwrap();
        assert_eq!(zipped.len(), 6);
        assert!(zipped.iter().all(|i| i[0] == i[2]));
        assert!(product(&[2, 3, 2], &names, &[vec!["a".into(), "b".into()]], 100).is_err());
        assert!(product(&[2, 3, 2], &names, &[], 5).is_err());
    }
}
