//! Wall-clock helpers. Capture times are `i64` nanoseconds since the UNIX
//! epoch, which covers the years 1678–2262 and subtracts without overflow
//! for any two times a rig sees.

use std::time::{SystemTime, UNIX_EPOCH};

/// Nanoseconds per second, for readable conversions.
pub const NS_PER_S: i64 = 1_000_000_000;

/// The current wall-clock time, ns since the UNIX epoch.
pub fn now_ns() -> i64 {
    let since = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("system clock is before 1970");
    i64::try_from(since.as_nanos()).expect("system clock is past 2262")
}
