/// A fixed-capacity UTF-8 text field (process names, reasons), zero padded.
pub type FixedText<const N: usize> = [u8; N];

/// Writes `s` into a fixed text field, truncated at a character boundary to fit.
pub fn write_text<const N: usize>(dst: &mut FixedText<N>, s: &str) {
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    dst.fill(0);
    dst[..end].copy_from_slice(&s.as_bytes()[..end]);
}

/// Reads a fixed text field up to its first zero byte; invalid UTF-8 is replaced, never trusted.
pub fn text_from_bytes(src: &[u8]) -> String {
    let end = src.iter().position(|&b| b == 0).unwrap_or(src.len());
    String::from_utf8_lossy(&src[..end]).into_owned()
}

pub(crate) use write_text as write;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_truncation() {
        let mut t: FixedText<8> = [0xff; 8];
        write(&mut t, "navigator");
        assert_eq!(text_from_bytes(&t), "navigato");
        write(&mut t, "ab");
        assert_eq!(text_from_bytes(&t), "ab");
        // "é" is two bytes: a cut in its middle moves back to the boundary.
        write(&mut t, "abcdefgé");
        assert_eq!(text_from_bytes(&t), "abcdefg");
    }
}
