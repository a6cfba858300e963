//! wisp-core's integration tests, one binary (one link instead of five):
//! each module holds one invariant, `common` the fixtures they share.
//! - `exact_arrival`: position keyframes land on their targets;
//! - `density_counts`: density keyframes fill every region with its count;
//! - `plausibility`: plausibility testing steers around colliders and keeps
//!   morphs in shape, exactly and deterministically;
//! - `shard_and_resume`: shards and resumed runs equal the whole run;
//! - `numerical_safety`: extreme valid scenes stay finite;
//! - `stagger`: staggered arrivals land in order over their spread;
//! - `avoid`: routes around colliders keep particles off them, exactly;
//! - `orientation`: particles tumble; orientation keyframes land exactly;
//! - `life`: births and deaths; keyframes keep their members alive.

#![allow(clippy::unwrap_used)]

mod avoid;
mod common;
mod density_counts;
mod exact_arrival;
mod life;
mod numerical_safety;
mod orientation;
mod plausibility;
mod shard_and_resume;
mod stagger;
