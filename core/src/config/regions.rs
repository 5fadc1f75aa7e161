//! `allocation.regions`: a number, or `auto` (ℓ chosen by [`crate::auto_l`]'s criterion).

/// `allocation.regions` as stored when the config says `auto`.
pub const AUTO: usize = 0;
/// Largest ℓ the criterion considers.
pub const MAX_CANDIDATES: usize = 12;

/// `regions: 3` or `regions: auto` ↔ 3 or [`AUTO`].
pub mod regions_serde {
    use super::AUTO;
    use serde::{Deserialize, Deserializer, Serializer};

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Raw {
        N(usize),
        S(String),
    }

    pub fn serialize<S: Serializer>(v: &usize, s: S) -> Result<S::Ok, S::Error> {
        if *v == AUTO {
            s.serialize_str("auto")
        } else {
            s.serialize_u64(*v as u64)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
        match Raw::deserialize(d)? {
            Raw::N(0) => Err(serde::de::Error::custom("allocation.regions: ℓ must be ≥ 1 (or auto)")),
            Raw::N(n) => Ok(n),
            Raw::S(s) if s == "auto" => Ok(AUTO),
            Raw::S(s) => {
                Err(serde::de::Error::custom(format!("allocation.regions: expected a number or auto, got '{s}'")))
            }
        }
    }
}
