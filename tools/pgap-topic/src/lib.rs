//! The library behind `pgap-topic`: the mapping of the Potential Gap topics to Foxglove channels
//! ([`viz`]), the `.pgaplog` → MCAP conversion ([`mcap`]) and a PNG picture of a run
//! ([`render`]). `sim-feeder run --mcap` uses it too, so every MCAP and the live view have the
//! same channels and schemas.
//!
//! Kept out of the `interfaces` crate on purpose: that is the vendor contract, and the Foxglove
//! SDK is no part of it.

pub mod mcap;
pub mod render;
pub mod viz;
