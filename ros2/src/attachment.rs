//! The attachment rmw_zenoh puts on every sample, query and reply: which
//! publisher sent it (its GID), its sequence number and its source time.
//!
//! The layout is the zenoh-ext serialization of `(i64, i64, [u8; 16])`:
//! the sequence number and the source timestamp (ns since the epoch) as
//! little-endian 8-byte integers, then the GID as a sequence (a length byte,
//! 16, and the bytes): 33 bytes. Publishers count from 1, one per put.
//! rmw_zenoh before Jazzy 0.2.4 wrote field names in front of each value
//! (77 bytes); that format is refused by name.

use zenoh_ext::{z_deserialize, z_serialize};

/// The 16-byte id of a publisher, client or server.
pub type Gid = [u8; 16];

/// One sample's attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's count of this sample, from 1.
    pub sequence: i64,
    /// When the publisher sent it, ns since the epoch on its clock.
    pub source_ns: i64,
    /// The publisher's GID.
    pub gid: Gid,
}

/// Why bytes are not an rmw_zenoh attachment.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AttachmentError {
    /// The keyed format of rmw_zenoh before Jazzy 0.2.4.
    #[error("an rmw_zenoh attachment of the format before Jazzy 0.2.4 (field names in front): update rmw_zenoh")]
    Keyed,
    /// Anything else.
    #[error("not an rmw_zenoh attachment ({0} bytes)")]
    Malformed(usize),
}

impl Attachment {
    /// The attachment's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        z_serialize(&(self.sequence, self.source_ns, self.gid))
            .to_bytes()
            .into_owned()
    }

    /// Reads an attachment; bytes after the 33 are ignored, as rmw_zenoh does.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, AttachmentError> {
        const KEYED: &[u8] = b"\x0fsequence_number";
        if bytes.starts_with(KEYED) {
            return Err(AttachmentError::Keyed);
        }
        let (sequence, source_ns, gid) = z_deserialize::<(i64, i64, Gid)>(&bytes.into())
            .map_err(|_| AttachmentError::Malformed(bytes.len()))?;
        Ok(Self {
            sequence,
            source_ns,
            gid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_is_rmw_zenohs() {
        let gid: Gid = core::array::from_fn(|i| i as u8);
        let attachment = Attachment {
            sequence: 7,
            source_ns: 1_700_000_000_000_000_000,
            gid,
        };
        let bytes = attachment.to_bytes();
        // As eclipse-zenoh 1.6.2's z_serialize((Int64(7), Int64(1.7e18), bytes(range(16)))).
        assert_eq!(
            hex(&bytes),
            "070000000000000000002a36fe9c971710000102030405060708090a0b0c0d0e0f"
        );
        assert_eq!(Attachment::from_bytes(&bytes), Ok(attachment));
    }

    #[test]
    fn bad_attachments_are_errors() {
        assert_eq!(
            Attachment::from_bytes(&[1, 2, 3]),
            Err(AttachmentError::Malformed(3))
        );
        let mut keyed = b"\x0fsequence_number".to_vec();
        keyed.extend_from_slice(&[0; 8]);
        assert_eq!(Attachment::from_bytes(&keyed), Err(AttachmentError::Keyed));
        // A GID of another length.
        let mut short = Attachment {
            sequence: 1,
            source_ns: 2,
            gid: [9; 16],
        }
        .to_bytes();
        short[16] = 15;
        assert!(Attachment::from_bytes(&short[..32]).is_err());
    }

    fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }
}
