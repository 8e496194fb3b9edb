//! Contiguous ranges of equal work: how a sequence of items (cells in index order) is split
//! over ranks.
//!
//! Given the items' weights w_0 … w_{n−1} (0 or 1 here: whether a cell is to be classified),
//! part p is the range of items whose prefix weight (the weight before them) lies in
//! [p·W/N, (p+1)·W/N), with W the total weight: every part gets ⌊W/N⌋ or ⌈W/N⌉ units of weight
//! (items of weight 0 go to the part on whose side they fall), the parts are disjoint, in order,
//! and cover 0..n. The split depends on the weights and N only, so every rank computes the same
//! one without communicating.

use std::ops::Range;

/// Split `0..selected.len()` into `parts` contiguous ranges holding equal numbers (⌊W/N⌋ or
/// ⌈W/N⌉) of selected items, in order and covering everything.
pub fn equal_ranges(selected: &[bool], parts: usize) -> Vec<Range<usize>> {
    assert!(parts > 0, "equal_ranges: at least one part");
    let total = selected.iter().filter(|&&s| s).count();
    // Part p starts at the first item whose prefix weight reaches ⌈p·W/N⌉ (p·W/N rounded up).
    let mut starts = Vec::with_capacity(parts + 1);
    starts.push(0);
    let mut p = 1;
    let mut seen = 0usize;
    for (i, &s) in selected.iter().enumerate() {
        while p < parts && seen * parts >= p * total {
            starts.push(i);
            p += 1;
        }
        seen += usize::from(s);
    }
    while starts.len() < parts + 1 {
        starts.push(selected.len());
    }
    *starts.last_mut().expect("parts + 1 starts") = selected.len();
    starts.windows(2).map(|w| w[0]..w[1]).collect()
}

/// Split `0..total` items of equal weight into `parts` contiguous ranges: part p is
/// `⌈p·n/N⌉ .. ⌈(p+1)·n/N⌉` (what [`equal_ranges`] gives for all items selected), so sizes
/// differ by at most one. O(N), for a sequence that is not held as a mask (the elements of a
/// sparse grid in their Z-order).
pub fn equal_split(total: usize, parts: usize) -> Vec<Range<usize>> {
    assert!(parts > 0, "equal_split: at least one part");
    (0..parts)
        .map(|p| (p * total).div_ceil(parts)..((p + 1) * total).div_ceil(parts))
        .collect()
}

/// The part of `ranges` (from [`equal_split`] or [`equal_ranges`]) holding item `i`.
pub fn part_of(ranges: &[Range<usize>], i: usize) -> usize {
    ranges.partition_point(|r| r.end <= i)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: the parts of every possible cut that are contiguous, ordered and covering,
    /// with the selected counts of the spec.
    fn check(selected: &[bool], parts: usize) {
        let r = equal_ranges(selected, parts);
        assert_eq!(r.len(), parts);
        assert_eq!(r[0].start, 0);
        assert_eq!(r[parts - 1].end, selected.len());
        for w in r.windows(2) {
            assert_eq!(w[0].end, w[1].start);
        }
        let total = selected.iter().filter(|&&s| s).count();
        for (p, range) in r.iter().enumerate() {
            let mine = selected[range.clone()].iter().filter(|&&s| s).count();
            // Exactly the units of weight in [p·W/N, (p+1)·W/N), rounded up at both ends.
            let expect = ((p + 1) * total).div_ceil(parts) - (p * total).div_ceil(parts);
            assert_eq!(mine, expect, "part {p} of {parts}, {total} selected");
        }
    }

    #[test]
    fn parts_are_contiguous_cover_everything_and_differ_by_at_most_one_selected_item() {
        let mut seed = 7u64;
        for n in [0, 1, 2, 5, 64, 1001] {
            for parts in 1..=5 {
                let sel: Vec<bool> = (0..n)
                    .map(|_| {
                        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
                        !(seed >> 33).is_multiple_of(3)
                    })
                    .collect();
                check(&sel, parts);
                check(&vec![true; n], parts);
                check(&vec![false; n], parts);
            }
        }
    }

    #[test]
    fn the_even_split_is_the_split_of_a_mask_of_selected_items_and_locates_every_item() {
        for n in [0, 1, 7, 64, 1001] {
            for parts in 1..=6 {
                let r = equal_split(n, parts);
                assert_eq!(r, equal_ranges(&vec![true; n], parts), "{n} {parts}");
                for i in 0..n {
                    let p = part_of(&r, i);
                    assert!(r[p].contains(&i), "{i} in part {p} of {r:?}");
                }
            }
        }
    }

    #[test]
    fn an_uneven_count_splits_at_the_rounded_up_fractions_of_the_total() {
        let r = equal_ranges(&[true; 10], 4);
        assert_eq!(r, vec![0..3, 3..5, 5..8, 8..10]);
        let lens: Vec<usize> = r.iter().map(|x| x.len()).collect();
        assert_eq!(lens.iter().max().unwrap() - lens.iter().min().unwrap(), 1);
    }
}
