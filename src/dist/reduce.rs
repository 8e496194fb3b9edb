//! Reduction operators of the collectives, applied element by element in a fixed order.
//!
//! [`Reduce::fold`] combines the ranks' vectors left to right (rank 0 first), so a floating-point
//! sum is one well-defined sequence of additions: `((v0 + v1) + v2) + …`. Max and min of `f64`
//! use [`f64::max`]/[`f64::min`] (a NaN loses to a number, as in IEEE 754 maxNum/minNum).

/// What a reduction computes, element by element.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reduce {
    /// The sum.
    Sum,
    /// The largest value.
    Max,
    /// The smallest value.
    Min,
}

/// A value a [`Reduce`] combines.
pub trait Reducible: Copy {
    /// `a ∘ b` for the operator `op`.
    fn combine(op: Reduce, a: Self, b: Self) -> Self;
}

impl Reducible for f64 {
    fn combine(op: Reduce, a: f64, b: f64) -> f64 {
        match op {
            Reduce::Sum => a + b,
            Reduce::Max => a.max(b),
            Reduce::Min => a.min(b),
        }
    }
}

impl Reducible for u64 {
    /// A sum past `u64::MAX` wraps (counts of cells or bytes never get there).
    fn combine(op: Reduce, a: u64, b: u64) -> u64 {
        match op {
            Reduce::Sum => a.wrapping_add(b),
            Reduce::Max => a.max(b),
            Reduce::Min => a.min(b),
        }
    }
}

impl Reduce {
    /// Fold `parts` (one vector per rank, in rank order, all of the same length) into `out`,
    /// element by element, left to right.
    pub fn fold<T: Reducible>(self, parts: &[Vec<T>], out: &mut [T]) {
        for (i, o) in out.iter_mut().enumerate() {
            let mut acc = parts[0][i];
            for p in &parts[1..] {
                acc = T::combine(self, acc, p[i]);
            }
            *o = acc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sum_of_floats_is_folded_left_to_right_in_rank_order() {
        // 1e16 + 1 + 1 loses both ones left to right; another order would keep them.
        let parts = vec![vec![1e16], vec![1.0], vec![1.0]];
        let mut out = [0.0];
        Reduce::Sum.fold(&parts, &mut out);
        assert_eq!(out[0], (1e16 + 1.0) + 1.0);
        assert_ne!(out[0], 1e16 + (1.0 + 1.0));
    }

    #[test]
    fn max_and_min_work_element_by_element_on_floats_and_integers() {
        let parts = vec![vec![3.0, -1.0], vec![2.0, 5.0], vec![4.0, 0.0]];
        let mut out = [0.0; 2];
        Reduce::Max.fold(&parts, &mut out);
        assert_eq!(out, [4.0, 5.0]);
        Reduce::Min.fold(&parts, &mut out);
        assert_eq!(out, [2.0, -1.0]);
        let parts = vec![vec![7u64, 1], vec![2, 9]];
        let mut out = [0u64; 2];
        Reduce::Sum.fold(&parts, &mut out);
        assert_eq!(out, [9, 10]);
        Reduce::Max.fold(&parts, &mut out);
        assert_eq!(out, [7, 9]);
        Reduce::Min.fold(&parts, &mut out);
        assert_eq!(out, [2, 1]);
    }
}
