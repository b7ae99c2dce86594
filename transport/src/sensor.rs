//! The synthetic sensor frame of `--sensor-bytes N`: a stand-in for a lidar scan or a depth
//! image, N bytes the world writes for each agent every tick and the agent reads whole.
//!
//! The frame is N/8 little-endian 64-bit words, word i = base + i, where base depends on the
//! tick and the agent. The agent sums every word (wrapping) and returns the sum in its command;
//! the world knows the sum in closed form, so it checks the frame was read whole without reading
//! it again. The game never looks at the frame: the trajectory is the same with or without it.

/// Largest frame accepted (64 MiB): far above any scan, low enough to refuse typos.
pub const MAX_SENSOR_BYTES: u64 = 64 << 20;

/// Refuse a frame size that is not a multiple of 8 bytes or is too large.
pub fn check_size(bytes: u64) -> Result<(), String> {
    if !bytes.is_multiple_of(8) {
        Err(format!(
            "--sensor-bytes must be a multiple of 8 bytes, got {bytes}"
        ))
    } else if bytes > MAX_SENSOR_BYTES {
        Err(format!(
            "--sensor-bytes must be at most {MAX_SENSOR_BYTES} (64 MiB), got {bytes}"
        ))
    } else {
        Ok(())
    }
}

/// The first word of agent `agent`'s frame of tick `tick` (a splitmix64 mix, so frames of
/// consecutive ticks differ in every word).
pub fn base(tick: u64, agent: u8) -> u64 {
    let mut z = tick
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(u64::from(agent) + 1);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The checksum of a whole frame of `bytes` bytes starting at `base`, in closed form.
pub fn expected_sum(bytes: u64, base: u64) -> u64 {
    let n = bytes / 8;
    // Σ (base + i) for i < n = n·base + n(n−1)/2, all wrapping.
    let tri = if n.is_multiple_of(2) {
        (n / 2).wrapping_mul(n.wrapping_sub(1))
    } else {
        n.wrapping_mul(n.wrapping_sub(1) / 2)
    };
    n.wrapping_mul(base).wrapping_add(tri)
}

/// Write the frame starting at `base` into `buf` (its length a multiple of 8).
pub fn fill(buf: &mut [u8], base: u64) {
    for (i, word) in buf.chunks_exact_mut(8).enumerate() {
        word.copy_from_slice(&base.wrapping_add(i as u64).to_le_bytes());
    }
}

/// Read a frame: the wrapping sum of its words.
pub fn checksum(buf: &[u8]) -> u64 {
    buf.chunks_exact(8).fold(0u64, |acc, w| {
        let mut b = [0u8; 8];
        b.copy_from_slice(w);
        acc.wrapping_add(u64::from_le_bytes(b))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_closed_form_is_the_sum() {
        for bytes in [0u64, 8, 16, 24, 4096, 65_536 + 8] {
            let b = base(7, 2);
            let mut buf = vec![0u8; bytes as usize];
            fill(&mut buf, b);
            assert_eq!(checksum(&buf), expected_sum(bytes, b), "{bytes} bytes");
        }
    }

    #[test]
    fn a_changed_or_missing_word_changes_the_sum() {
        let b = base(3, 0);
        let mut buf = vec![0u8; 1024];
        fill(&mut buf, b);
        let whole = checksum(&buf);
        buf[512] ^= 1;
        assert_ne!(checksum(&buf), whole);
        assert_ne!(checksum(&buf[..1016]), expected_sum(1024, b));
        assert_ne!(base(3, 0), base(4, 0));
        assert_ne!(base(3, 0), base(3, 1));
    }

    #[test]
    fn sizes_are_checked() {
        assert!(check_size(0).is_ok());
        assert!(check_size(1 << 20).is_ok());
        assert!(check_size(12)
            .expect_err("12 is refused")
            .contains("multiple of 8"));
        assert!(check_size(MAX_SENSOR_BYTES + 8).is_err());
    }
}
