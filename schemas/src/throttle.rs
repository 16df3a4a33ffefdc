//! How often a service logs a refusal it keeps counting: every service refuses malformed
//! or out-of-range messages with a typed error, counts them, and logs the first ten and then
//! every hundredth, so that a flood of bad input is seen without flooding the log.

/// Whether the `n`-th event of a kind, counting from 1, gets a log line: the first ten,
/// then every hundredth.
pub fn logged(n: u64) -> bool {
    n <= 10 || n.is_multiple_of(100)
}

#[cfg(test)]
mod tests {
    use super::logged;

    #[test]
    fn the_first_ten_then_every_hundredth_are_logged() {
        let lines: Vec<u64> = (1..=1000).filter(|n| logged(*n)).collect();
        let mut want: Vec<u64> = (1..=10).collect();
        want.extend((1..=10).map(|k| 100 * k));
        assert_eq!(lines, want);
    }
}
