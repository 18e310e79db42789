//! Restart back-off: doubles from `initial` up to `max`.

use std::time::Duration;

pub fn delay(initial_ms: u64, max_ms: u64, restarts_so_far: u32) -> Duration {
    let factor = 1u64
        .checked_shl(restarts_so_far.min(20))
        .unwrap_or(u64::MAX);
    Duration::from_millis(initial_ms.saturating_mul(factor).min(max_ms))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubles_then_caps() {
        assert_eq!(delay(100, 1000, 0), Duration::from_millis(100));
        assert_eq!(delay(100, 1000, 1), Duration::from_millis(200));
        assert_eq!(delay(100, 1000, 3), Duration::from_millis(800));
        assert_eq!(delay(100, 1000, 4), Duration::from_millis(1000));
        assert_eq!(delay(100, 1000, 200), Duration::from_millis(1000));
    }
}
