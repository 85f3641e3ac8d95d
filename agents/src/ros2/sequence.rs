//! Losses upstream of pwf, from rmw_zenoh's sequence numbers: each
//! publisher (GID) numbers its samples from 1, so a jump is a loss and a
//! number seen again is a repeat. A publisher first seen mid-stream starts
//! the count there: what it sent before pwf listened is not a loss.

use std::collections::HashMap;

use pwf_ros2::Gid;

/// What a sample's number says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// The first from its publisher, or the one after the last.
    InOrder,
    /// `n` numbers were skipped before it.
    Gap(u64),
    /// At or before a number seen already: a repeat or reordering.
    Repeat,
}

/// The last number seen of each publisher of one topic.
#[derive(Debug, Default)]
pub struct Sequences {
    last: HashMap<Gid, i64>,
}

impl Sequences {
    /// Takes publisher `gid`'s sample `sequence`.
    pub fn see(&mut self, gid: Gid, sequence: i64) -> Seen {
        match self.last.insert(gid, sequence) {
            None => Seen::InOrder,
            Some(last) if sequence == last + 1 => Seen::InOrder,
            Some(last) if sequence > last => Seen::Gap((sequence - last - 1) as u64),
            Some(last) => {
                self.last.insert(gid, last);
                Seen::Repeat
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_repeats_and_publishers_apart() {
        let mut s = Sequences::default();
        let (a, b) = ([1; 16], [2; 16]);
        assert_eq!(s.see(a, 5), Seen::InOrder);
        assert_eq!(s.see(a, 6), Seen::InOrder);
        assert_eq!(s.see(b, 1), Seen::InOrder);
        assert_eq!(s.see(a, 9), Seen::Gap(2));
        assert_eq!(s.see(a, 9), Seen::Repeat);
        assert_eq!(s.see(a, 3), Seen::Repeat);
        assert_eq!(s.see(a, 10), Seen::InOrder);
        assert_eq!(s.see(b, 2), Seen::InOrder);
    }
}
