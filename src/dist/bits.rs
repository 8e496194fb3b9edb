//! Cell masks on the wire: eight cells a byte, least significant bit first.

/// `cells` packed into ⌈len/8⌉ bytes: cell i is bit i % 8 of byte i / 8.
pub fn pack(cells: &[bool]) -> Vec<u8> {
    cells
        .chunks(8)
        .map(|c| {
            c.iter()
                .enumerate()
                .fold(0u8, |b, (i, &x)| b | (u8::from(x) << i))
        })
        .collect()
}

/// The first `out.len()` cells of `bytes` (from [`pack`]) written into `out`.
pub fn unpack_into(bytes: &[u8], out: &mut [bool]) {
    assert!(
        bytes.len() * 8 >= out.len(),
        "unpack_into: {} bytes hold fewer than {} cells",
        bytes.len(),
        out.len()
    );
    for (i, o) in out.iter_mut().enumerate() {
        *o = bytes[i / 8] >> (i % 8) & 1 == 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mask_survives_packing_at_every_length_around_a_byte() {
        for n in 0usize..20 {
            let cells: Vec<bool> = (0..n).map(|i| (i * 7 + 3) % 5 < 2).collect();
            let bytes = pack(&cells);
            assert_eq!(bytes.len(), n.div_ceil(8));
            let mut back = vec![false; n];
            unpack_into(&bytes, &mut back);
            assert_eq!(back, cells);
        }
        assert_eq!(pack(&[true, false, false, true]), vec![0b1001]);
    }
}
